"""Simulates a co-simulation FMU with fmpy.simulate_fmu and writes the result as CSV.

Usage: simulate_plant.py FMU OUT.csv --stop T --step H [--input VAR=TABLE.csv]...
                         [--start NAME=VALUE]... [--prefix PREFIX]

--step is fmpy's output_interval, which for co-simulation is the communication step.
An input table is a CSV file with a header and the columns time,value; fmpy interpolates
it linearly at each communication point. Start values are converted to the type of their
variable in the model description. The CSV has the column `time`, then PREFIX + name for
every output, with floats written by repr (shortest round trip) and Booleans as 0/1.
"""

import argparse
import csv
import sys

import numpy as np
from fmpy import read_model_description, simulate_fmu


def read_table(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], [r for r in rows[1:] if r]
    if len(header) < 2:
        raise SystemExit(f"{path}: expected the columns time,value, got {header}")
    return [(float(r[0]), float(r[1])) for r in rows]


def typed(variable, text):
    if variable.type == "Real":
        return float(text)
    if variable.type in ("Integer", "Enumeration"):
        return int(text)
    if variable.type == "Boolean":
        if text not in ("true", "false", "1", "0"):
            raise SystemExit(f"{variable.name}={text}: not a Boolean")
        return text in ("true", "1")
    return text


def number(value):
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmu")
    parser.add_argument("output")
    parser.add_argument("--stop", type=float, required=True)
    parser.add_argument("--step", type=float, required=True)
    parser.add_argument("--input", action="append", default=[], metavar="VAR=TABLE.csv")
    parser.add_argument("--start", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--prefix", default="")
    args = parser.parse_args()

    md = read_model_description(args.fmu)
    variables = {v.name: v for v in md.modelVariables}

    start_values = {}
    for item in args.start:
        name, _, text = item.partition("=")
        if name not in variables:
            raise SystemExit(f"--start {item}: no variable {name}")
        start_values[name] = typed(variables[name], text.strip())

    signals = None
    if args.input:
        tables = {}
        for item in args.input:
            name, _, path = item.partition("=")
            if name not in variables or variables[name].causality != "input":
                raise SystemExit(f"--input {item}: {name} is not an input")
            tables[name] = read_table(path)
        times = next(iter(tables.values()))
        times = [t for t, _ in times]
        for name, table in tables.items():
            if [t for t, _ in table] != times:
                raise SystemExit(f"--input {name}: the tables must share their times")
        dtype = [("time", np.float64)] + [(name, np.float64) for name in tables]
        signals = np.array(
            [tuple([t] + [tables[n][i][1] for n in tables]) for i, t in enumerate(times)],
            dtype=dtype,
        )

    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    result = simulate_fmu(
        args.fmu,
        fmi_type="CoSimulation",
        start_time=0.0,
        stop_time=args.stop,
        output_interval=args.step,
        start_values=start_values,
        input=signals,
        output=outputs,
    )

    with open(args.output, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(["time"] + [args.prefix + name for name in outputs])
        for row in result:
            writer.writerow([number(row["time"])] + [number(row[name]) for name in outputs])
    print(f"{len(result)} rows, last time {number(result[-1]['time'])}")


if __name__ == "__main__":
    sys.exit(main())
