"""The wrapper of 95ca62c against the runs stored under the one before it (results/activated-bonds, 4a9a76f):
the smoke cell and funnel of seed 1 at 1e5 Pa, run again by the command line (``-argv``: the stress as
before) and by the document's activation section (``-doc``). Prints, for each, whether the steps are the
same and every metric that differs (the first stored runs did not record ``test_script_hash``).

Usage: python3 results/activated-bonds/wrapper-check/compare.py
"""

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
for name in ("simple-shear-smoke-seed1-activated-100000", "repose-smoke-seed1-activated-100000"):
    stored = json.loads((HERE.parent / name / "result.json").read_text())
    for how in ("argv", "doc"):
        again = json.loads((HERE / f"{name}-{how}" / "result.json").read_text())
        a, b = stored["metrics"], again["metrics"]
        differ = {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}
        print(f"{name} by {how}: steps {again['steps']} (stored {stored['steps']}), differing metrics {differ}")
