"""The sequential route and the posterior, on planted data: an analytic simulator with seed
scatter, known true parameters, and a third factor that no target sees."""

import numpy as np
import pandas as pd
import pytest

from soilstudy import doe, posterior, rsm, sequential
from soilstudy.posterior import Goal

BOUNDS = {"a": (0.1, 0.5), "b": (0.0, 0.2), "c": (0.0, 1.0)}  # c moves no response
SCATTER = 0.5  # the simulator's seed scatter
SE = 0.5  # the lab's standard error of each target


def mean_response(p):
    a, b = (p["a"] - 0.1) / 0.4, p["b"] / 0.2
    return {"y1": 30 + 10 * a + 4 * b, "y2": 25 + 3 * a - 8 * b + 2 * a * b}


def simulator(rng, calls=None):
    def run(points, seeds):
        if calls is not None:
            calls.extend(seeds)
        return [{k: v + rng.normal(0, SCATTER) for k, v in mean_response(p).items()} for p in points]
    return run


def planted(rep):
    """A true parameter set and the lab's targets measured on it (with the lab's own error)."""
    rng = np.random.default_rng(rep)
    true = {"a": rng.uniform(0.2, 0.4), "b": rng.uniform(0.05, 0.15), "c": rng.uniform(0, 1)}
    goals = [Goal(k, v + rng.normal(0, SE), SE, 1.5) for k, v in mean_response(true).items()]
    return rng, true, goals


@pytest.mark.xdist_group("sequential")
def test_sequential_route_recovers_the_planted_parameters_and_names_the_one_no_target_sees():
    reps = 50
    covered = {"a": 0, "b": 0}
    runs, stops, unseen_ratio, flags = [], [], [], []
    for rep in range(reps):
        rng, true, goals = planted(rep)
        res = sequential.calibrate(simulator(rng), BOUNDS, goals, budget=30, seed=rep)
        post = res.posterior
        for k in covered:
            lo, hi = post.credible[k]
            covered[k] += lo <= true[k] <= hi
        runs.append(res.n_runs)
        stops.append(res.stopped)
        unseen_ratio.append(post.sd_ratio["c"])
        flags.append(post.identified)
    for k, n in covered.items():
        assert n / reps >= 0.90, f"{k}: the 95 % interval held the truth in {n} of {reps}"
    assert min(unseen_ratio) > 0.8, f"c, which no target sees, had posterior/prior sd {min(unseen_ratio):.2f}"
    assert all(f["a"] and f["b"] and not f["c"] for f in flags)
    # the route's own stop: the predictive of both targets within their tolerance, before any budget
    assert all(s == "tolerance" for s in stops), stops


def test_a_gp_left_to_fit_its_own_noise_calls_the_surface_known_too_early():
    """Without replicates the GP takes the seed scatter for signal: the noise it finds is far below
    the scatter planted, which is why the route measures it on replicates at the box's centre."""
    rng, _, goals = planted(0)
    fitted = sequential.calibrate(simulator(rng), BOUNDS, goals, budget=30, seed=0, replicates=0, n_start=8)
    rng, _, goals = planted(0)
    measured = sequential.calibrate(simulator(rng), BOUNDS, goals, budget=30, seed=0)
    assert max(fitted.noise_sd.values()) < 0.2 * SCATTER, fitted.noise_sd
    assert all(0.3 * SCATTER < s < 2 * SCATTER for s in measured.noise_sd.values()), measured.noise_sd


def seeded(calls=None, fail_first=False):
    """The planted simulator with each run's scatter drawn from its own seed, as a simulation's is; with
    ``fail_first`` the first point of every batch fails."""
    def run(points, seeds):
        if calls is not None:
            calls.extend(seeds)
        out = [{k: v + np.random.default_rng(s).normal(0, SCATTER) for k, v in mean_response(p).items()}
               for p, s in zip(points, seeds, strict=True)]
        if fail_first:
            out[0] = {"reason": "jammed"}
        return out
    return run


def test_a_failed_run_is_kept_with_its_reason():
    _, _, goals = planted(3)
    tight = [Goal(g.response, g.value, g.se, 0.05) for g in goals]  # never met: the start and two batches
    calls = []
    res = sequential.calibrate(seeded(calls, fail_first=True), BOUNDS, tight, budget=16, seed=3)
    failed = res.runs[res.runs["y1"].isna()]
    assert len(res.runs) == 16 and len(failed) == 3 and set(failed["reason"]) == {"jammed"}
    assert list(res.runs["seed"]) == calls  # every run asked for is in the table, the failed ones too


def test_a_calibration_resumed_from_its_runs_goes_on_as_if_never_stopped():
    _, _, goals = planted(4)
    tight = [Goal(g.response, g.value, g.se, 0.05) for g in goals]  # never met: the route runs to its budget
    whole = sequential.calibrate(seeded(), BOUNDS, tight, budget=20, seed=4)
    first = sequential.calibrate(seeded(), BOUNDS, tight, budget=14, seed=4)
    assert first.n_runs == 14 and whole.n_runs == 20
    again = []
    resumed = sequential.calibrate(seeded(again), BOUNDS, tight, budget=20, seed=4, done=first.runs)
    assert len(again) == 6  # only the runs it lacked
    cols = ["seed", *BOUNDS, "y1", "y2"]
    pd.testing.assert_frame_equal(resumed.runs[cols].astype(float), whole.runs[cols].astype(float))
    assert resumed.posterior.estimate == pytest.approx(whole.posterior.estimate, rel=1e-9)


def test_bad_bounds_and_goals_say_what_to_fix():
    rng, _, goals = planted(0)
    with pytest.raises(Exception, match="must exceed its low"):
        sequential.calibrate(simulator(rng), {"a": (0.5, 0.1)}, goals)
    with pytest.raises(Exception, match="must be positive"):
        sequential.calibrate(simulator(rng), BOUNDS, [Goal("y1", 30.0, 0.0, 1.0)])
    with pytest.raises(Exception, match="at least 1"):
        sequential.calibrate(simulator(rng), BOUNDS, goals, batch=0)


def doe_cases(reps: int = 50):
    """The planted studies on a 17-point Box-Behnken: (number of replicates whose 95 % interval held the
    truth, by factor a and b; the unseen factor c's posterior sd over prior sd in each replicate)."""
    space = doe.FactorSpace(tuple(doe.Factor(n, s, lo, hi) for (n, (lo, hi)), s in zip(BOUNDS.items(), "ABC",
                                                                                         strict=True)))
    design = doe.box_behnken(space, center=5, seed=0)
    covered, ratios = {"a": 0, "b": 0}, []
    for rep in range(reps):
        rng, true, goals = planted(rep)
        y = pd.DataFrame([{k: v + rng.normal(0, SCATTER) for k, v in mean_response(r).items()}
                          for _, r in design[space.names].iterrows()])
        data = pd.concat([design[space.names], y], axis=1)
        fits = {r: rsm.fit(data, r, space, order="quadratic") for r in ("y1", "y2")}
        post = posterior.of(posterior.SurfaceSurrogate(fits), goals, BOUNDS, n=1500, seed=rep)
        for k in covered:
            lo, hi = post.credible[k]
            covered[k] += lo <= true[k] <= hi
        ratios.append(post.sd_ratio["c"])
    return covered, ratios


@pytest.mark.xdist_group("sequential")
def test_the_doe_routes_posterior_over_its_fitted_surfaces_covers_the_planted_parameters():
    """The same posterior over a Box-Behnken's quadratic fits (no new runs): the truth within the 95 %
    interval in at least 90 % of 50 planted studies, c reported as unidentified."""
    covered, ratios = doe_cases()
    assert all(n >= 45 for n in covered.values()), covered
    assert min(ratios) > 0.8, min(ratios)


def test_the_report_names_the_factor_the_targets_leave_open(tmp_path):
    from soilstudy import posterior_report

    rng, _, goals = planted(1)
    res = sequential.calibrate(simulator(rng), BOUNDS, goals, budget=20, seed=1)
    lines = posterior_report.lines({"Every target": res.posterior}, tmp_path, tmp_path)
    rows = {ln.split("|")[1].strip(): ln for ln in lines if ln.startswith("| ") and ln.count("|") == 7}
    assert rows["c"].rstrip(" |").endswith("no") and rows["a"].rstrip(" |").endswith("yes")
    assert (tmp_path / "posterior_every_target.png").stat().st_size > 10_000
