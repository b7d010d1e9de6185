"""The periodic ridge (yade_scripts/ridge.py with geometry.periodic): one period of an endless ridge,
every model moulded alike on the same specimen, a bonded ridge that stands and one that falls."""

import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from soilstudy import extension, simulate

yade = pytest.mark.skipif(not Path(simulate.YADE_PYTHON).exists() or shutil.which("yade") is None,
                          reason="Debian's yade package is not installed (make test installs it)")

# half the field's ridge and scraper (0.3 m high, 0.6 m foot, a 0.7 m blade) on a 0.65 m period, with the
# smoke aggregates (5-7 cm): 655 aggregates, about 30 s of YADE a run
HALF = {"periodic": True, "length_m": 0.65, "height_m": 0.3, "top_width_m": 0.4, "bottom_width_m": 0.6,
        "scraper_length_m": 0.7, "scraper_height_m": 0.3, "scraper_radius_m": 0.2, "scraper_depth_m": 0.15,
        "anchored_base": True, "numerical_damping": 0.2}


def _runs(tmp_path, strengths):
    docs = [simulate.build_params("ridge", "smoke", 3, overrides={**HALF, "bond_strength_Pa": s}) for s in strengths]
    with ThreadPoolExecutor(max_workers=2) as ex:
        out = list(ex.map(lambda kd: simulate.run("ridge", kd[1], timeout=900, run_dir=tmp_path / str(kd[0])),
                          enumerate(docs)))
    for r in out:
        assert r.ok, f"ridge failed: {r.reason} (log {r.log})"
    return out


def test_a_period_too_short_for_the_blades_or_ends_to_anchor_are_refused():
    with pytest.raises(simulate.ParameterError, match=r"length_m \(its period\) must be at least 1.1"):
        simulate.build_params("ridge", "smoke", 1, overrides={"periodic": True, "length_m": 0.6})
    with pytest.raises(simulate.ParameterError, match="no ends to anchor"):
        simulate.build_params("ridge", "smoke", 1, overrides={"periodic": True, "length_m": 1.2,
                                                              "anchored_ends": True})
    doc = simulate.build_params("ridge", "smoke", 1, overrides={"periodic": True, "length_m": 1.2})
    assert doc["geometry"]["periodic"] is True


@pytest.mark.yade
@yade
def test_every_model_is_moulded_alike_and_only_a_strong_enough_bond_keeps_the_ridge(tmp_path):
    hm, linear, weak, strong = _runs(tmp_path, [0.0, extension.LINEAR_BASELINE_Pa, 3e3, 3e5])
    runs = (hm, linear, weak, strong)
    # one specimen: the same aggregates at the same places, the same moulded height, whatever the law
    assert len({r.metrics["specimen_hash"] for r in runs}) == 1
    assert len({r.metrics["clumps"] for r in runs}) == 1
    h0 = hm.metrics["height_moulded_m"]
    assert all(abs(r.metrics["height_moulded_m"] - h0) < 1e-3 for r in runs)
    assert all(r.metrics["periodic"] == 1 and r.metrics["slot_clumps"] > 0 for r in runs)
    # the stations lie inside the period, away from where the blades started
    xs = hm.metrics["stations_m"]
    assert -0.325 < xs[0] < xs[-1] < 0.325
    # the unbonded laws slump and are cut down; a bond of 3e5 Pa keeps the ridge's height,
    # one of 3e3 Pa (a hundredth) does not: the test can fail the bonded soil
    assert hm.metrics["height_after_m"] < 0.8 * h0 and linear.metrics["height_after_m"] < 0.8 * h0
    assert strong.metrics["height_after_m"] > 0.95 * h0
    assert weak.metrics["height_after_m"] < strong.metrics["height_after_m"] - 0.05
    assert strong.metrics["bonds_at_end"] < strong.metrics["bonds_before_scraper"] <= strong.metrics["bonds_made"]
