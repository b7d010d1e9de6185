"""The runs a study would start next, without starting any: a check that a change to the code keeps
the run keys of a study in progress (its finished runs are reused, so the runs it asks for next are
those an interrupted start had in flight).

The study's finished runs are copied to a scratch folder (the study's own folder is not touched) and
the study is started there with a runner that records the folder of each run it would submit, and
stops when it first waits for one; the first ``--runs`` are printed.

Usage: .venv/bin/python bench/next_runs.py [--config study.toml] [--folder results/default] [--runs 2]
"""

import argparse
import concurrent.futures
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from soilstudy import study  # noqa: E402


class Enough(Exception):
    pass


def next_runs(config: Path, folder: Path, runs: int) -> list[str]:
    wanted: list[str] = []

    def submit(self, doc):
        wanted.append(self._run_dir(doc).name)
        f = concurrent.futures.Future()  # fails when the study first waits: it has submitted its batch
        f.set_exception(Enough())
        return f

    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp) / folder.name
        shutil.copytree(folder, scratch, ignore=shutil.ignore_patterns(".lock", "fills"))
        for d in (scratch / "runs").iterdir():
            if not (d / "result.json").exists():
                shutil.rmtree(d)
        study.Runner._submit = submit
        try:
            study.run_study(study.load_config(config), scratch)
        except Enough:
            pass
    return wanted[:runs]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="study.toml")
    ap.add_argument("--folder", default="results/default")
    ap.add_argument("--runs", type=int, default=2)
    a = ap.parse_args()
    for name in next_runs(Path(a.config), Path(a.folder), a.runs):
        print(name)


if __name__ == "__main__":
    main()
