"""A planted soil: the study's three responses as known functions of the contact parameters, with a
seed scatter like the standard study's, and a runner with the study runner's ``evaluate``.

The calibration routes (the paper's designs, the sequential route, GrainLearning) can run on it in
seconds, side by side, against a truth they do not see: ``TRUTH`` meets the lab's three targets
exactly. Soil friction and rolling friction raise both angles, the surface energy raises the
repose angle and the cohesion; the restitution and the steel's parameters do nothing, as the
standard screening found for most of them. The scatter (sd 1.56 deg, 1.18 deg, 4.5 kPa) is the
standard study's pure error (docs/findings.md).
"""

from __future__ import annotations

import numpy as np

from soilstudy.points import PointResult

SCATTER = {"repose_angle_deg": 1.56, "friction_angle_deg": 1.18, "cohesion_kPa": 4.5}


def mean_response(c: dict) -> dict:
    """The responses' means at the contact parameters ``c`` (the parameter documents' keys)."""
    fs, rs, se = c["friction_soil"], c["rolling_soil"], c["surface_energy_J_m2"]
    return {"repose_angle_deg": 8.7 + 18.0 * np.tanh(2.2 * fs) + 80.0 * rs + 6.0 * se,
            "friction_angle_deg": 12.5 + 25.0 * (1.0 - np.exp(-2.5 * fs)) + 20.0 * rs,
            "cohesion_kPa": 2.0 + 56.0 * se ** 1.2}


def _truth(targets: dict) -> dict:
    """The setting at which the planted means meet ``targets`` (solved once, by least squares)."""
    from scipy.optimize import least_squares

    def res(x):
        m = mean_response({"friction_soil": x[0], "rolling_soil": x[1], "surface_energy_J_m2": x[2]})
        return [(m[k] - targets[k]) / SCATTER[k] for k in SCATTER]

    x = least_squares(res, [0.4, 0.1, 0.6], bounds=([0.2, 0.05, 0.0], [0.9, 0.2, 1.0]), xtol=1e-12).x
    return {"friction_soil": float(x[0]), "rolling_soil": float(x[1]), "surface_energy": float(x[2])}


class PlantedRunner:
    """The study runner's ``evaluate`` over the planted soil: a run's responses are the means at its
    contact parameters plus a normal scatter drawn from its seed, so a point rerun on its seed gives
    the same values, as a simulation does."""

    def __init__(self):
        self.executed, self.reused, self.yade_seconds, self.stage_runs = 0, 0, 0.0, {}
        self.warnings, self.folder = [], None

    def evaluate(self, stage: str, points, tests=None) -> list[PointResult]:
        out = []
        for p in points:
            rng = np.random.default_rng(p.seed)
            m = mean_response(p.contact)
            y = {k: float(v + SCATTER[k] * rng.standard_normal()) for k, v in m.items()}
            out.append(PointResult(p, y, {}, []))
            self.executed += 1
            self.stage_runs[stage] = self.stage_runs.get(stage, 0) + 1
        return out
