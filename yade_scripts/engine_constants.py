"""The engine constants a run of a parameter document uses: the damping ratios that give its
restitution coefficients in this build, its time step and its rolling stiffness.

``contact.Scene`` finds each damping ratio by bisection on real impacts at the run's own
time-step safety; this script builds that scene from a document and prints what it found,
so that a material card can hand them to a scene that is not this project's.

Usage: /usr/bin/python3 engine_constants.py PARAMS.json   (prints one JSON object)
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import contact  # noqa: E402
import params  # noqa: E402


def main():
    if len(sys.argv) != 2:
        print("usage: engine_constants.py PARAMS.json", file=sys.stderr)
        sys.exit(2)
    try:
        doc = params.load(sys.argv[1])
    except params.ParameterError as exc:
        print(f"bad parameter document: {exc}", file=sys.stderr)
        sys.exit(2)
    ns = contact.boot(1)
    sc = contact.Scene(ns, doc)
    print(json.dumps({"beta": sc.beta, "timestep_s": sc.dt, "krot": sc.krot, "warnings": sc.warnings}))


if __name__ == "__main__":
    main()
