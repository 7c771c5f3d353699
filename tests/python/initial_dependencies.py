"""Checks an FMU's declared InitialUnknowns dependencies against what it does.

For every known of initialization mode (input, or parameter with initial="exact"), at
several base points, the known is perturbed within its [min, max] in initialization mode
of a fresh instance, and every initial unknown is read and compared with the base
point's value (exactly: a change in the last bit is a dependency too). A change in an
unknown the declaration says does not depend on that known is a problem. Declared
dependencies never seen to change anything are reported, not failed: a dependency may
show only at points the search does not visit.

String parameters are not perturbed (the text a model reads from them, a file or a port,
is not a value to nudge): their declared dependencies are reported as "not perturbed".

Usage: initial_dependencies.py FMU
Prints one line per finding and, last, "N undeclared dependenc(ies) in FMU"; exits 1 if
N > 0 or a base point cannot be initialized.
"""

import contextlib
import io
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

# Base points beyond the start values, per model: every optional effect switched on, so
# that parameters which matter only then (a seed without noise does nothing) are seen.
ACTIVE = {
    "kite_plant": {
        "u": 0.1, "phi0": 0.2, "psi0": 0.5,
        "turbulence_intensity": 0.2, "gust_amplitude": 0.3, "wind_direction_rate": 0.1,
        "noise_std": 0.01, "noise_bias_theta": 0.01, "noise_bias_phi": -0.01,
        "encoder_resolution": 0.001, "measurement_latency": 0.1,
        "steering_lag": 0.2, "steering_offset": 0.05, "steering_asymmetry": 0.2,
        "steering_saturation": 0.5, "gain_airspeed_exponent": 1.0,
    },
    "kite_plant_dynamic": {"u": 0.1, "phi0": 0.2, "psi0": 0.5, "shear_exponent": 0.14},
    "kite_controller": {"theta": 0.6, "phi": 0.1, "psi": 0.2, "psi_dot": 0.1},
}


def number(text, kind):
    if text is None:
        return None
    return float(text) if kind == "Real" else int(text)


def start_value(v):
    if v.type == "Boolean":
        return v.start in ("true", "1", True)
    if v.type == "String":
        return v.start
    return number(v.start, v.type)


def candidates(v, value):
    """Perturbed values of known v around value, inside its [min, max]."""
    if v.type == "Boolean":
        return [not value]
    lo = number(v.min, v.type)
    hi = number(v.max, v.type)
    if v.type == "Integer":
        steps = [1, -1, 2, -2]
    else:
        span = (hi - lo) if lo is not None and hi is not None else max(1.0, abs(value))
        # Steps across the range, and small ones about the value (a wide range, such as
        # f_c's, may leave every step across it refused by another check).
        near = 0.05 * abs(value) if value else 0.01 * span
        steps = [0.1 * span, -0.1 * span, 0.3 * span, -0.3 * span, 0.01 * span, near, -near]
    out = []
    for step in steps:
        x = value + step
        if (lo is None or x >= lo) and (hi is None or x <= hi) and x != value:
            out.append(x)
    return out


class Probe:
    def __init__(self, path):
        self.md = read_model_description(path)
        self.unzipped = extract(path)
        self.unknowns = [u.variable for u in self.md.initialUnknowns]

    def set(self, v, value):
        s, vr = self.slave, [v.valueReference]
        {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean}[v.type](
            vr, [value]
        )

    def initial_values(self, assignments):
        """The initial unknowns after setting assignments in initialization mode, or
        None if the FMU refuses them."""
        # A fresh instance each time (fmpy's freeInstance also unloads the library).
        s = self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzipped,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="probe",
        )
        s.instantiate()
        try:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            for v, value in assignments:
                self.set(v, value)
            values = []
            for u in self.unknowns:
                get = {"Real": s.getReal, "Integer": s.getInteger, "Boolean": s.getBoolean}
                values.append(get[u.type]([u.valueReference])[0])
            return values
        except Exception:
            return None
        finally:
            s.freeInstance()


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    probe = Probe(argv[1])
    md = probe.md
    identifier = md.coSimulation.modelIdentifier
    knowns = [
        v for v in md.modelVariables
        if v.causality == "input" or (v.causality == "parameter" and v.initial in (None, "exact"))
    ]
    declared = {
        u.variable.name: None if u.dependencies is None else {d.name for d in u.dependencies}
        for u in md.initialUnknowns
    }
    by_name = {v.name: v for v in md.modelVariables}
    bases = [{}]
    bases += [{v.name: not start_value(v)} for v in knowns if v.type == "Boolean"]
    if identifier in ACTIVE:
        bases.append(ACTIVE[identifier])

    observed = {u.name: set() for u in probe.unknowns}
    accepted = {v.name: 0 for v in knowns if v.type != "String"}
    failures = 0
    for base in bases:
        point = {v.name: start_value(v) for v in knowns}
        point.update(base)
        fixed = [(by_name[n], x) for n, x in base.items()]
        reference = probe.initial_values(fixed)
        if reference is None:
            print(f"base point {base} does not initialize")
            failures += 1
            continue
        for known in knowns:
            if known.type == "String":
                continue
            for x in candidates(known, point[known.name]):
                # Refused values (a Ts that leaves f_c above Nyquist) log an error: hush.
                with contextlib.redirect_stdout(io.StringIO()):
                    values = probe.initial_values(fixed + [(known, x)])
                if values is None:
                    continue
                accepted[known.name] += 1
                for u, a, b in zip(probe.unknowns, reference, values):
                    if a != b:
                        observed[u.name].add(known.name)

    undeclared = 0
    strings = {v.name for v in knowns if v.type == "String"}
    for u in probe.unknowns:
        deps = declared[u.name]
        seen = observed[u.name]
        if deps is None:
            print(f"{u.name}: declares no dependencies (every known); observed {sorted(seen)}")
            continue
        for name in sorted(seen - deps):
            print(f"{u.name}: changes with {name}, which it does not declare")
            undeclared += 1
        unseen = deps - seen
        for name in sorted(unseen - strings):
            print(f"{u.name}: declares {name}, never seen to change it")
        for name in sorted(unseen & strings):
            print(f"{u.name}: declares {name} (String, not perturbed)")
        print(f"{u.name}: observed {sorted(seen)}")
    # A known whose every perturbation was refused was never tested: that is a failure.
    untested = sorted(name for name, n in accepted.items() if n == 0)
    for name in untested:
        print(f"{name}: every perturbation was refused, so it was never tested")
    print(f"{undeclared} undeclared dependenc(ies) in {argv[1]}")
    return 1 if undeclared or failures or untested else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
