"""Validates an FMU with fmpy: prints every problem found and exits with 1 if there is any.

Usage: validate.py FMU
"""

import sys

from fmpy.validation import validate_fmu


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    problems = validate_fmu(argv[1])
    for problem in problems:
        print(f"problem: {problem}")
    print(f"{len(problems)} problem(s) in {argv[1]}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
