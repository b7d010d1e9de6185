"""What the route comparison's scripts share: the runner of a simulator (the planted soil, or the
study's YADE runner at a fidelity), the contact parameters of a point, and the confirmation of a
calibrated point against the lab's targets on new seeds."""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import planted_soil  # noqa: E402

from soilstudy import confirmation, study  # noqa: E402
from soilstudy.points import Point  # noqa: E402

CONFIRM_SEED = 900_000  # the confirmation's seeds: far from every route's own


def load(config: str, fidelity: str | None):
    return study.load_config(config, fidelity=fidelity)


def runner_for(simulator: str, cfg, folder: Path, reuse: Path | None = None):
    """The planted soil's runner, or the study's (YADE, cached in ``folder``/runs). With ``reuse``, a
    study folder, its finished runs are linked into ``folder``/runs first, so that a route's documents
    that study already ran are read, not run again (their YADE time still counts in the route's)."""
    if simulator == "planted":
        return planted_soil.PlantedRunner()
    runs = folder / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    for r in sorted((Path(reuse) / "runs").glob("*/result.json")) if reuse else ():
        link = runs / r.parent.name
        if not link.exists() and json.loads(r.read_text()).get("status") == "ok":  # a failed run is retried here
            link.symlink_to(r.parent.resolve(), target_is_directory=True)
    return study.Runner(cfg, folder)


def yade_h(runner) -> float:
    """The hours of YADE time of every run a route used, those reused from an earlier start too (their
    CPU time); the planted soil's runs cost none."""
    if isinstance(runner, planted_soil.PlantedRunner):
        return 0.0
    return runner.accounts()["used_yade_s"] / 3600


def contact_of(cfg, natural: dict) -> dict:
    return study._contact(cfg, natural)


def confirm(runner, cfg, natural: dict, seeds: int = 3, first: int = CONFIRM_SEED) -> dict:
    """The mean response over ``seeds`` new seeds (from ``first``) at ``natural`` and its relative error
    against each target."""
    pts = [Point(f"confirm{j + 1}", contact_of(cfg, natural), first + j) for j in range(seeds)]
    _, record = confirmation.run(runner, pts, cfg.targets, None, study.RESPONSES)
    return {r: {"mean": c["mean"], "n": c["n"], "error_pct": c["relative_error_pct"]} for r, c in record.items()}


def truth(cfg) -> dict | None:
    return planted_soil._truth({k: v.value for k, v in cfg.targets.items()})
