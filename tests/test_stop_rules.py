"""The virtual tests' stop rules: a shear load stops once its peak is behind it, a repose
run once its heap's angle is steady, and only then.

Pure Python (the rules are functions of the recorded series); the real runs that use them
are in test_yade.py.
"""

import math
import sys

import numpy as np
import pytest

from soilstudy import simulate

sys.path.insert(0, str(simulate.SCRIPTS))  # shear.py imports its neighbours


shear, repose = simulate.load_script("shear"), simulate.load_script("repose")

XS = [6e-3 * k / 200 for k in range(201)]  # 200 samples over 6 mm, as in the standard cell


def _record(peak_at_m, drop, noise=0.0, seed=0):
    """Rises linearly to 300 kPa at ``peak_at_m``, then falls linearly by ``drop`` of it per mm."""
    rng = np.random.default_rng(seed)
    taus = [300 * x / peak_at_m if x <= peak_at_m else 300 * (1 - drop * (x - peak_at_m) / 1e-3) for x in XS]
    return [t * (1 + noise * rng.standard_normal()) for t in taus]


def test_stops_a_millimetre_past_a_clear_peak_and_keeps_the_peak():
    taus = _record(3e-3, 0.2)
    k = shear.stop_index(XS, taus, 1e-3)
    assert k is not None
    assert XS[k] >= 3e-3 + 1e-3  # not before the box has moved 1 mm past the maximum
    assert XS[k] < 6e-3 - 1e-3  # and well before the end: it saves shearing
    w = len(taus) // 40
    full, cut = shear.peak_of(taus, w), shear.peak_of(taus[:k + 1], w)
    assert cut == full  # same value, same sample, and found (not "still rising")
    assert not cut[2]


def test_never_stops_a_rising_record_or_a_plateau_or_when_disabled():
    rising = [100 + 50 * x / 6e-3 for x in XS]
    assert shear.stop_index(XS, rising, 1e-3) is None
    assert shear.peak_of(rising)[2]  # flagged: the stress at the end is reported
    # a noisy plateau (5 % scatter per sample) never averages 10 % below its maximum
    plateau = [300 * (1 + 0.05 * math.sin(7.3 * k)) for k in range(len(XS))]
    assert shear.stop_index(XS, plateau, 1e-3) is None
    assert shear.stop_index(XS, _record(3e-3, 0.2), 0.0) is None


def test_a_dip_shorter_than_the_distance_does_not_stop_a_load_that_rises_again():
    # 25 % down for 0.6 mm after a first maximum at 2 mm, then higher: a later, real peak
    taus = []
    for x in XS:
        if x <= 2e-3:
            taus.append(250 * x / 2e-3)
        elif x <= 2.6e-3:
            taus.append(250 * 0.75)
        else:
            taus.append(250 * 0.75 + 100 * (x - 2.6e-3) / 1e-3)
    assert shear.stop_index(XS, taus, 1e-3) is None
    assert shear.stop_index(XS, taus, 0.3e-3) is not None  # a shorter distance would have stopped it


@pytest.mark.parametrize("seed", range(5))
def test_noise_does_not_move_the_peak(seed):
    taus = _record(3.5e-3, 0.15, noise=0.03, seed=seed)
    k = shear.stop_index(XS, taus, 1e-3)
    assert k is not None
    w = len(taus) // 40
    assert shear.peak_of(taus[:k + 1], w) == shear.peak_of(taus, w)


def test_repose_angle_is_steady_only_over_three_close_readings():
    assert repose.steady([33.0, 30.0, 30.1, 30.15])
    assert not repose.steady([30.0, 30.1])  # too few readings
    assert not repose.steady([30.0, 30.5, 30.1])  # 0.5 deg apart: the heap still moves
    assert not repose.steady([None, 30.0, 30.0])  # a reading without enough sectors
    assert not repose.steady([30.0, 30.0, 30.0 + repose.STEADY_DEG + 0.01])
