"""The ring against the periodic cell: the comparison's statistics on planted data, and its config."""

import numpy as np
import pandas as pd
import pytest

from soilstudy import shear_bias
from soilstudy.errors import ConfigError


def _planted(rng, bias, sd_ring, sd_peri, n=3, points=("optimum",)):
    rows = []
    for p in points:
        for test, mu, sd in (("shear", 28.0, sd_ring), ("simple-shear", 28.0 + bias, sd_peri)):
            for s in range(n):
                rows.append({"point": p, "test": test, "seed": s, "friction_angle_deg": rng.normal(mu, sd),
                             "cohesion_kPa": rng.normal(5.0, sd)})
    return pd.DataFrame(rows)


def test_the_difference_and_its_welch_interval_by_hand():
    runs = pd.DataFrame([{"point": "a", "test": t, "seed": s, "friction_angle_deg": v, "cohesion_kPa": 0.0}
                         for t, vals in (("shear", [30.0, 31.0, 32.0]), ("simple-shear", [26.0, 28.0, 27.0, 29.0]))
                         for s, v in enumerate(vals)])
    r = shear_bias.compare(runs).set_index("response").loc["friction_angle_deg"]
    a, b = np.array([30.0, 31.0, 32.0]), np.array([26.0, 28.0, 27.0, 29.0])
    va, vb = a.var(ddof=1) / 3, b.var(ddof=1) / 4
    df = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 3)  # Welch-Satterthwaite
    from scipy.stats import t

    half = t.ppf(0.975, df) * np.sqrt(va + vb)
    assert r["difference"] == pytest.approx(27.5 - 31.0)
    assert (r["ci_low"], r["ci_high"]) == pytest.approx((-3.5 - half, -3.5 + half))


def test_the_interval_covers_a_planted_bias_19_times_in_20_with_unequal_scatter():
    rng = np.random.default_rng(5)
    hits = 0
    for _ in range(400):
        r = shear_bias.compare(_planted(rng, bias=-2.0, sd_ring=1.9, sd_peri=0.5)).iloc[0]
        hits += r["ci_low"] <= -2.0 <= r["ci_high"]
    assert 0.93 <= hits / 400 <= 0.97


def test_a_planted_bias_is_found_and_none_is_found_where_none_was_planted():
    rng = np.random.default_rng(2)
    big = shear_bias.compare(_planted(rng, bias=-6.0, sd_ring=1.0, sd_peri=0.5, n=5)).iloc[0]
    none = shear_bias.compare(_planted(rng, bias=0.0, sd_ring=1.0, sd_peri=0.5, n=5)).iloc[0]
    assert big["ci_high"] < 0 and big["p"] < 0.01
    assert none["ci_low"] < 0 < none["ci_high"]


def test_the_design_spans_the_leaning_factor_and_the_config_is_checked():
    d = shear_bias.design({"X2": 0.3, "X3": -1.0}, "X2", 3)
    assert [c["X2"] for _, c in d] == [0.3, -1.0, 1.0] and all(c["X3"] == -1.0 for _, c in d)
    assert shear_bias.parse({"points": 2, "seeds": 3}, "s.toml") == shear_bias.BiasConfig(2, 3)
    for bad, msg in (({"seeds": 1}, "at least 2"), ({"points": 4}, "at most 3"), ({"seed": 3}, "unknown key")):
        with pytest.raises(ConfigError, match=msg):
            shear_bias.parse(bad, "s.toml")
