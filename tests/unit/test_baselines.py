"""Case 2 (eq. 39), the PI line and the oracle feed-forward against hand computations and the plant."""

import math

import numpy as np
import pytest

from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.controllers import DiscretePI, Observation, QuasiStaticInverse, SingleNeuron
from narmax_ctrl.metrics import tracking_metrics
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine


def obs(e, k=0, r=0.0):
    return Observation(k=k, t=k * 1e-5, r=r, r_prev=e, y_prev=0.0, x=(0.0, 0.0), u_prev=0.0)


def neuron_u(a, b, phi, e):
    return a * (1 - math.exp(-b * (e - phi))) / (1 + math.exp(-b * (e - phi)))  # eq. (39) as printed


def test_single_neuron_update_is_the_gradient_of_half_e_squared():
    """With de/du = -1 (known positive direction), one step moves theta by -Ts eta P2 d(e^2/2)/d theta."""
    c = SingleNeuron(1e-5, eta=1.0, P2=1200.0, a0=0.8, b0=1.3, phi0=0.1)
    e, h = 0.7, 1e-7
    theta = np.array([0.8, 1.3, 0.1])
    grad_u = np.array([(neuron_u(*(theta + h * np.eye(3)[i]), e) - neuron_u(*(theta - h * np.eye(3)[i]), e)) / (2 * h)
                       for i in range(3)])  # fmt: skip
    u = c.step(obs(e))
    expected = theta + 1e-5 * 1.0 * 1200.0 * e * grad_u  # -d(e^2/2)/dtheta = e du/dtheta
    assert (c.a, c.b, c.phi) == pytest.approx(tuple(expected), rel=1e-7)
    assert u == pytest.approx(neuron_u(c.a, c.b, c.phi, e), rel=1e-12)


def test_pi_by_hand_and_anti_windup():
    c = DiscretePI(1e-4, Kp=0.5, Ki=100.0, u_bounds=(-1.0, 1.0))
    assert c.step(obs(0.2)) == pytest.approx(0.5 * 0.2 + 100 * 1e-4 * 0.2)
    assert c.step(obs(0.3)) == pytest.approx(0.5 * 0.3 + 100 * 1e-4 * 0.5)
    c = DiscretePI(1.0, Kp=0.0, Ki=1.0, u_bounds=(-1.0, 1.0))
    for _ in range(5):
        c.step(obs(0.6))  # integral stops growing once it would pass the bound
    assert c.integral == pytest.approx(0.6)


def closed_loop(ctrl, Ts, duration=0.5, **plant_kw):
    grid = TimeGrid(Ts, 1e-4, duration)
    plant = BuckConverter(grid.sim_dt, **plant_kw)
    c = ctrl(plant)
    traj = run(plant, c, Sine(), grid, -1.0, 1.0, 500.0)
    return tracking_metrics(traj, Sine().period, -1.0, 1.0)


def test_oracle_is_within_a_hundredth_of_a_volt():
    m = closed_loop(lambda p: QuasiStaticInverse(1e-4, p, Sine()), 1e-4)
    assert m["max_abs_e_after_first_period"] < 0.012


def test_oracle_without_the_delay_term_is_far_off():
    """The same inverse ignoring zeta is off by about 1.4 V: the delayed term matters."""

    class NoDelay(QuasiStaticInverse):
        def step(self, o):
            z = self.plant.zeta
            self.plant.zeta = 0.0
            try:
                return super().step(o)
            finally:
                self.plant.zeta = z

    m = closed_loop(lambda p: NoDelay(1e-4, p, Sine()), 1e-4)
    assert 1.0 < m["max_abs_e_after_first_period"] < 2.0


@pytest.mark.slow
def test_case2_tracks_only_when_sampled_fast():
    fast = closed_loop(lambda p: SingleNeuron(2e-5), 2e-5, duration=1.0)
    assert fast["sum_abs_e"] == pytest.approx(130, rel=0.05) and fast["max_abs_e_after_first_period"] < 0.035
    slow = closed_loop(lambda p: SingleNeuron(1e-4), 1e-4, duration=0.3)
    assert slow["sum_abs_e"] is None or slow["max_abs_e_after_first_period"] > 10
