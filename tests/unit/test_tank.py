"""The second plant, HeatedTank, against its closed-form solution."""

import numpy as np
import pytest

from narmax_ctrl.plants import HeatedTank


def test_step_response_is_the_first_order_solution_delayed():
    p = HeatedTank(Ts=2.0, tau=60.0, K=50.0, T_a=20.0, c=0.0, delay=1.0)
    res = p.simulate(np.full(200, 0.5))
    t = res.t - 1.0  # the output is the temperature 1 s earlier
    expected = 20.0 + 25.0 * (1.0 - np.exp(-t / 60.0))
    assert res.y == pytest.approx(expected, abs=1e-9)
    assert res.x[:, 0] == pytest.approx(20.0 + 25.0 * (1.0 - np.exp(-res.t / 60.0)), abs=1e-9)


def test_accuracy_does_not_depend_on_the_controller_period():
    u = np.repeat(np.random.default_rng(0).uniform(0, 1, 30), 10)
    coarse = HeatedTank(Ts=2.0, delay=3.3).simulate(u)
    fine = HeatedTank(Ts=1.0, delay=3.3).simulate(np.repeat(u, 2))
    assert np.max(np.abs(fine.y[1::2] - coarse.y)) < 1e-3  # linear history reads, smooth temperature


@pytest.mark.parametrize("c", [0.0, 0.8])
def test_steady_input_inverts_steady_output(c):
    p = HeatedTank(c=c)
    u = np.linspace(0, 1, 11)
    assert p.steady_input(p.steady_output(u)) == pytest.approx(u, abs=1e-12)
    assert p.simulate(np.full(1000, 0.6)).y[-1] == pytest.approx(p.steady_output(0.6), abs=1e-6)  # 33 tau


def test_bad_parameters():
    with pytest.raises(ValueError, match="tau"):
        HeatedTank(tau=0.0)
