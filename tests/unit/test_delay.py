"""DelayedOutput: exact for cubics, the geometric sum, and the tau -> 0 limit."""

import math

import numpy as np
import pytest

from narmax_ctrl.plants import DelayedOutput


def fill(d: DelayedOutput, w, dw, n: int) -> None:
    d.reset(w(0.0))
    d.set_right_slope(dw(0.0))
    for i in range(1, n + 1):
        d.append(w(i * d.h), dw(i * d.h))


def test_hermite_is_exact_for_cubics():
    w = lambda t: 2.0 - 3.0 * t + 0.5 * t**2 + 4.0 * t**3  # noqa: E731
    dw = lambda t: -3.0 + t + 12.0 * t**2  # noqa: E731
    d = DelayedOutput(h=0.1, zeta=0.5, tau=lambda t: 0.0, tau_max=1.0)
    fill(d, w, dw, 20)
    for s in np.linspace(0.0, 2.0, 37):
        assert d.w_at(s) == pytest.approx(w(s), rel=1e-12, abs=1e-12)


def test_constant_delay_gives_the_geometric_sum_until_t_zero():
    """w = 1, tau = 0.3: v(t) = sum_{j <= t/0.3} zeta^j (the chain stops below t = 0)."""
    zeta = 0.4
    d = DelayedOutput(h=0.01, zeta=zeta, tau=lambda t: 0.3, tau_max=0.3, rtol=1e-12)
    fill(d, lambda t: 1.0, lambda t: 0.0, 200)
    for t in (0.1, 0.35, 0.95, 2.0):
        expected = sum(zeta**j for j in range(int(t / 0.3 + 1e-12) + 1))
        assert d.output(t, 1.0) == pytest.approx(expected, rel=1e-12)


def test_vanishing_delay_tends_to_w_over_one_minus_zeta():
    d = DelayedOutput(h=0.01, zeta=0.1, tau=lambda t: 0.0, tau_max=0.02, rtol=1e-12)
    fill(d, lambda t: math.sin(t), lambda t: math.cos(t), 100)
    assert d.output(1.0, math.sin(1.0)) == pytest.approx(math.sin(1.0) / 0.9, rel=1e-11)


def test_ring_buffer_holds_the_whole_chain():
    """Long runs reuse the buffer; the chain never reaches overwritten points."""
    d = DelayedOutput(h=0.001, zeta=0.1, tau=lambda t: 0.02, tau_max=0.02, rtol=1e-9)
    w = lambda t: math.cos(3 * t)  # noqa: E731
    fill(d, w, lambda t: -3 * math.sin(3 * t), 10 * d.size)
    t = 10 * d.size * d.h
    expected = sum(0.1**j * w(t - 0.02 * j) for j in range(d.n_terms + 1))
    assert d.output(t, w(t)) == pytest.approx(expected, rel=1e-9)


def test_zeta_out_of_range():
    with pytest.raises(ValueError, match="zeta"):
        DelayedOutput(h=0.1, zeta=1.0, tau=lambda t: 0.0, tau_max=0.1)
