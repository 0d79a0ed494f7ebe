"""The corner finder on curves with a known corner; the stability limits against their definitions."""

import numpy as np
import pytest

from narmax_ctrl.analysis import case1_radius, corner, pi_radius, stability_limit
from narmax_ctrl.plants import BuckConverter


@pytest.mark.parametrize("knee", [3, 5, 7])
def test_corner_of_a_broken_line(knee):
    ts = np.logspace(-5, -2, 10)
    x = np.log(ts)
    y = np.where(np.arange(10) <= knee, 0.1 * (x - x[knee]), 2.5 * (x - x[knee]))  # flat, then steep
    i, fits = corner(ts, np.exp(y + 1.0))
    assert i == knee
    assert fits[0][0] == pytest.approx(0.1, abs=1e-9) and fits[1][0] == pytest.approx(2.5, abs=1e-9)


def test_corner_survives_noise():
    rng = np.random.default_rng(0)
    ts = np.logspace(-5, -2, 12)
    x = np.log(ts)
    y = np.where(np.arange(12) <= 6, 0.0, 2.0 * (x - x[6])) + rng.normal(0, 0.05, 12)
    assert corner(ts, np.exp(y))[0] in (5, 6, 7)


def test_stability_limits_are_where_the_radius_crosses_one():
    buck = BuckConverter(uncertainty=False, delay=False)
    for radius in (lambda T: case1_radius(buck, T), lambda T: pi_radius(buck, T)):
        lim = stability_limit(radius)
        assert radius(0.99 * lim) < 1.0 < radius(1.01 * lim)
    assert case1_radius(buck, 1e-4) > 3.0 and case1_radius(buck, 1e-5) < 1.0  # the printed gains at 1e-4
    assert stability_limit(lambda T: case1_radius(buck, T)) == pytest.approx(2.5e-5, rel=0.1)
