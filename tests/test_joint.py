"""The joint calibration (soilstudy/joint.py) on planted data with a specimen effect and unequal scatter."""

import numpy as np
import pandas as pd
import pytest

from soilstudy import joint
from soilstudy.errors import AnalysisError

# two parameters in coded units (the soil friction, the bond strength), three targets, a 2^2 design
# with a centre point, five seeds; each seed is one specimen for every point (an offset for every
# response and, for the cohesion, a slope of its own in the strength) and the scatter grows
# sixfold from the quietest point to the noisiest
DESIGN = [(-1, -1), (1, -1), (-1, 1), (1, 1), (0, 0)]
TRUE = {"repose_angle_deg": (32.0, 3.0, 1.0), "friction_angle_deg": (28.0, 2.0, -1.5),
        "cohesion_kPa": (30.0, 1.0, 15.0)}
SEED_SD = {"repose_angle_deg": 1.0, "friction_angle_deg": 0.8, "cohesion_kPa": 4.0}
NOISE = {"repose_angle_deg": 0.5, "friction_angle_deg": 0.5, "cohesion_kPa": 2.0}
POINT_SCALE = [0.5, 1.0, 2.0, 1.0, 3.0]
LAB_SE = {"repose_angle_deg": 0.2, "friction_angle_deg": 0.2, "cohesion_kPa": 1.1}
X_TRUE = np.array([0.2, -0.3])


def planted_runs(rng, seeds=5, noise=1.0):
    rows = []
    for s in range(seeds):
        u = {r: rng.normal(0, SEED_SD[r] * noise) for r in TRUE}
        slope = rng.normal(0, 2.0 * noise)
        for (x1, x2), k in zip(DESIGN, POINT_SCALE, strict=True):
            row = {"friction": x1, "strength": x2, "seed": s}
            for r, (a, b1, b2) in TRUE.items():
                row[r] = (a + b1 * x1 + b2 * x2 + u[r] + (slope * x2 if r == "cohesion_kPa" else 0.0)
                          + rng.normal(0, NOISE[r] * k * noise))
            rows.append(row)
    return pd.DataFrame(rows)


def lab_targets(rng, noise=1.0):
    return {r: (a + b1 * X_TRUE[0] + b2 * X_TRUE[1] + rng.normal(0, LAB_SE[r] * noise), LAB_SE[r])
            for r, (a, b1, b2) in TRUE.items()}


def test_without_noise_the_planted_point_comes_back():
    rng = np.random.default_rng(0)
    cal = joint.calibrate(planted_runs(rng, noise=0.0), ["friction", "strength"], lab_targets(rng, noise=0.0), rng=1)
    assert [cal.coded["friction"], cal.coded["strength"]] == pytest.approx(X_TRUE, abs=1e-9)
    assert all(abs(m) < 1e-6 for m in cal.misfit.values())


def test_the_intervals_cover_the_planted_point_95_times_in_100_with_a_seed_effect_and_unequal_scatter():
    rng = np.random.default_rng(1)
    n, hits = 400, np.zeros(2)
    for _ in range(n):
        cal = joint.calibrate(planted_runs(rng), ["friction", "strength"], lab_targets(rng), draws=2000, rng=rng)
        for j, f in enumerate(("friction", "strength")):
            lo, hi = cal.interval[f]
            hits[j] += lo <= X_TRUE[j] <= hi
    assert np.all(hits / n >= 0.93) and np.all(hits / n <= 0.985)  # measured 0.9575 and 0.955


def test_the_mixed_models_wald_interval_would_not_have_covered():
    """The reason the calibration does not use MixedLM's intervals: on the same planted data, with five
    seeds, the Wald interval of the cohesion's intercept covers its true value too rarely."""
    rng = np.random.default_rng(3)
    n, hits = 200, 0
    for _ in range(n):
        m = joint.mixed_model(planted_runs(rng), ["friction", "strength"], "cohesion_kPa")
        lo, hi = m.conf_int().loc["Intercept"]
        hits += lo <= TRUE["cohesion_kPa"][0] <= hi
    assert hits / n < 0.92  # measured 0.885


def test_what_the_data_cannot_support_is_refused():
    rng = np.random.default_rng(4)
    runs = planted_runs(rng)
    t = lab_targets(rng)
    with pytest.raises(AnalysisError, match="at least as many targets"):
        joint.calibrate(runs, ["friction", "strength"], {"cohesion_kPa": t["cohesion_kPa"]})
    with pytest.raises(AnalysisError, match="at least three"):
        joint.calibrate(runs[runs["seed"] < 2], ["friction", "strength"], t)
    with pytest.raises(AnalysisError, match="do not span"):
        joint.calibrate(runs[~((runs["seed"] == 0) & (runs["strength"] != -1))], ["friction", "strength"], t)
    with pytest.raises(AnalysisError, match="lack column"):
        joint.calibrate(runs, ["friction", "moisture"], t)


# the study's own case (study.toml [joint]): a 3 x 4 grid of soil friction and sigma_b in coded units, the
# two targets phi and c that fix the two parameters exactly (no misfit left to test), five seeds with a
# seed effect (an offset per response and, for the cohesion, a slope in the strength) and unequal
# scatter; the slopes as the standard runs gave them (phi falls 15 deg from 1.0 to 0.5 times the
# optimum's friction, c rises 30 kPa from 7e5 to 1e6 Pa), the lab's se of the targets
GRID = [(x1, x2) for x1 in (-1.0, 0.0, 1.0) for x2 in (-1.0, -0.2, 0.4, 1.0)]
TWO = {"friction_angle_deg": (26.0, 7.5, -2.3), "cohesion_kPa": (35.0, -15.0, 25.0)}
TWO_SEED_SD = {"friction_angle_deg": 1.0, "cohesion_kPa": 4.0}
TWO_NOISE = {"friction_angle_deg": 0.6, "cohesion_kPa": 3.0}
TWO_SE = {"friction_angle_deg": 0.35, "cohesion_kPa": 2.0}


@pytest.mark.parametrize("x_true", [(0.34, -0.34), (0.34, -1.23)], ids=["inside", "beyond the lowest strength"])
def test_on_the_studys_grid_two_targets_cover_the_planted_point_inside_and_just_beyond_the_design(x_true):
    rng = np.random.default_rng(7)
    scale = rng.uniform(0.5, 3.0, len(GRID))  # the scatter differs sixfold between points
    n, hits = 400, np.zeros(2)
    for _ in range(n):
        rows = []
        for s in range(5):
            u = {r: rng.normal(0, TWO_SEED_SD[r]) for r in TWO}
            slope = rng.normal(0, 2.0)
            for (x1, x2), k in zip(GRID, scale, strict=True):
                row = {"friction": x1, "strength": x2, "seed": s}
                for r, (a, b1, b2) in TWO.items():
                    row[r] = (a + b1 * x1 + b2 * x2 + u[r] + (slope * x2 if r == "cohesion_kPa" else 0.0)
                              + rng.normal(0, TWO_NOISE[r] * k))
                rows.append(row)
        lab = {r: (a + b1 * x_true[0] + b2 * x_true[1] + rng.normal(0, TWO_SE[r]), TWO_SE[r])
               for r, (a, b1, b2) in TWO.items()}
        cal = joint.calibrate(pd.DataFrame(rows), ["friction", "strength"], lab, draws=2000, rng=rng)
        for j, f in enumerate(("friction", "strength")):
            lo, hi = cal.interval[f]
            hits[j] += lo <= x_true[j] <= hi
    # measured 0.9675 and 0.9725 inside, 0.9675 and 0.9525 beyond (friction, strength)
    assert np.all(hits / n >= 0.93) and np.all(hits / n <= 0.985), hits / n
