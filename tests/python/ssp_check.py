"""SSP files in other tools.

Usage:
  ssp_check.py validate FILE...     each .ssd (or the SystemStructure.ssd of each .ssp)
                                    against fmpy's SSP 1.0 schemas
  ssp_check.py libcosim SSP STOP    libcosim opens SSP as it is (its step from the file)
                                    and runs it to STOP [s]; prints the time it reached
  ssp_check.py record SSP STOP OUT.csv COMPONENT.VARIABLE...
                                    the same, one step at a time, writing the time and
                                    each Real variable after every step (floats by repr);
                                    an argument COMPONENT.VARIABLE=TEXT sets a String
                                    variable's initial value instead (a port, a path)
"""

import os
import sys
import zipfile


def validate(paths):
    from lxml import etree
    import fmpy.ssp.ssd as ssd

    schemas = os.path.join(os.path.dirname(ssd.__file__), "schema")
    schema = etree.XMLSchema(file=os.path.join(schemas, "SystemStructureDescription.xsd"))
    failed = 0
    for path in paths:
        if path.endswith(".ssp"):
            with zipfile.ZipFile(path) as archive:
                root = etree.fromstring(archive.read("SystemStructure.ssd"))
            # fmpy's own reader validates too, and resolves the archive's resources.
            ssd.read_ssd(path, validate=True)
        else:
            root = etree.parse(path).getroot()
        if schema.validate(root):
            print(f"valid: {path}")
        else:
            failed += 1
            for entry in schema.error_log:
                print(f"invalid: {path}: line {entry.line}: {entry.message}")
    return 1 if failed else 0


def libcosim(path, stop):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp_path=path)
    if not execution.simulate_until(target_time=round(float(stop) * 1e9)):
        print(f"libcosim: simulate_until failed for {path}")
        return 1
    status = execution.status()
    print(f"reached {status.current_time * 1e-9:.6f} s, error code {status.error_code}")
    return 0 if status.error_code == 0 else 1


def record(path, stop, out, names):
    import csv

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp_path=path)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    slaves = {s.name.decode(): s.index for s in execution.slave_infos()}
    def reference(name):
        component, _, variable = name.partition(".")
        if component not in slaves:
            raise SystemExit(f"{name}: no component {component} in {path}")
        found = [v.reference for v in execution.slave_variables(slave_index=slaves[component])
                 if v.name.decode() == variable]
        if not found:
            raise SystemExit(f"{name}: no variable {variable}")
        return slaves[component], found[0]

    columns = []
    for name in [n for n in names if "=" in n]:
        target, _, text = name.partition("=")
        slave, ref = reference(target)
        if not execution.string_initial_value(slave_index=slave, variable_reference=ref,
                                              value=text):
            raise SystemExit(f"{name}: libcosim refused the initial value")
    names = [n for n in names if "=" not in n]
    for name in names:
        columns.append(reference(name))
    stop_ns = round(float(stop) * 1e9)
    with open(out, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(["time"] + names)
        while execution.status().current_time < stop_ns:
            if not execution.step():
                print(f"libcosim: a step failed at {execution.status().current_time} ns")
                return 1
            time = execution.status().current_time * 1e-9
            values = [observer.last_real_values(slave_index=s, variable_references=[r])[0]
                      for s, r in columns]
            writer.writerow([repr(time)] + [repr(v) for v in values])
    return 0


def main(argv):
    if len(argv) >= 3 and argv[1] == "validate":
        return validate(argv[2:])
    if len(argv) == 4 and argv[1] == "libcosim":
        return libcosim(argv[2], argv[3])
    if len(argv) >= 6 and argv[1] == "record":
        return record(argv[2], argv[3], argv[4], argv[5:])
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
