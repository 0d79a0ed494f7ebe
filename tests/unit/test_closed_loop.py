"""The loop's two time grids, its recording convention, early stops, and the metrics."""

import math

import numpy as np
import pytest

from narmax_ctrl.closed_loop import TimeGrid, run, simulate
from narmax_ctrl.controllers import Controller, Observation, QuasiStaticInverse
from narmax_ctrl.experiment import noise_free_metrics
from narmax_ctrl.metrics import tracking_metrics
from narmax_ctrl.plants import BuckConverter, Plant
from narmax_ctrl.signals import Sine, Step


class Integrator(Plant):
    """y(t) = integral of u: exact for a held input, so every sample is known by hand."""

    state_names = ("y",)

    def reset(self) -> float:
        self._k, self._y = 0, 0.0
        return 0.0

    def step(self, u: float) -> float:
        self._k += 1
        self._y += u * self.Ts
        return self._y

    @property
    def t(self) -> float:
        return self._k * self.Ts

    @property
    def state(self) -> tuple[float, ...]:
        return (self._y,)


class Recorder(Controller):
    """u_k = a + b k; remembers every observation."""

    signal_names = ("k",)

    def __init__(self, Ts, a=1.0, b=0.0, blow_up_at=None):
        super().__init__(Ts)
        self.a, self.b, self.blow_up_at = a, b, blow_up_at

    def reset(self):
        self.seen: list[Observation] = []

    def step(self, obs):
        self.seen.append(obs)
        if obs.k == self.blow_up_at:
            return math.nan
        return self.a + self.b * obs.k

    def signals(self):
        return (float(self.seen[-1].k),)


def test_time_grid_both_ways():
    g = TimeGrid(Ts=1e-5, report_dt=1e-4, duration=0.01)
    assert (g.sim_dt, g.ctrl_every, g.report_every, g.n_report, g.n_sim) == (1e-5, 1, 10, 100, 1000)
    g = TimeGrid(Ts=2e-4, report_dt=1e-4, duration=0.01)
    assert (g.sim_dt, g.ctrl_every, g.report_every, g.n_report) == (1e-4, 2, 1, 100)
    with pytest.raises(ValueError, match="integer multiples"):
        TimeGrid(Ts=3e-5, report_dt=1e-4, duration=1.0)


def test_recording_convention_fast_controller():
    """Ts = report_dt / 4: y[j] = v(t[j]), u[j] the input of the last controller period before t[j]."""
    grid = TimeGrid(Ts=0.25, report_dt=1.0, duration=3.0)
    ctrl = Recorder(0.25, a=1.0, b=1.0)  # u_k = 1 + k
    traj = run(Integrator(0.25), ctrl, Step(0.0, 2.0, 0.0), grid, -100, 100, 1e9)
    assert traj.t == pytest.approx([1.0, 2.0, 3.0])
    k_last = np.array([3, 7, 11])
    assert traj.u == pytest.approx(1 + k_last)
    expected_y = [0.25 * sum(1 + k for k in range(n + 1)) for n in k_last]
    assert traj.y == pytest.approx(expected_y)
    assert traj.signals[:, 0] == pytest.approx(k_last)
    # the controller saw y_{k-1} = y(t_k), targets r_k = r(t_{k+1}), r_prev = r(t_k)
    o = ctrl.seen[5]
    assert o.t == pytest.approx(1.25) and o.y_prev == pytest.approx(0.25 * sum(1 + k for k in range(5)))
    assert ctrl.seen[0].r_prev == 2.0 and ctrl.seen[0].u_prev == 0.0 and ctrl.seen[1].u_prev == 1.0
    assert traj.steps_completed == 12 and not traj.diverged


def test_slow_controller_holds_its_input():
    grid = TimeGrid(Ts=2.0, report_dt=1.0, duration=4.0)
    traj = run(Integrator(1.0), Recorder(2.0, a=1.0, b=1.0), Step(), grid, -100, 100, 1e9)
    assert traj.u == pytest.approx([1, 1, 2, 2])
    assert traj.y == pytest.approx([1, 2, 4, 6])
    assert traj.steps_completed == 2


def test_saturation_is_applied_and_recorded():
    grid = TimeGrid(Ts=1.0, report_dt=1.0, duration=3.0)
    traj = run(Integrator(1.0), Recorder(1.0, a=5.0), Step(), grid, -1.0, 2.0, 1e9)
    assert traj.u == pytest.approx([2, 2, 2]) and traj.u_raw == pytest.approx([5, 5, 5])
    m = tracking_metrics(traj, 0.0, -1.0, 2.0)
    assert m["u_saturated_fraction"] == 1.0 and m["u_max"] == 2.0


def test_divergence_stops_and_keeps_the_partial_run():
    grid = TimeGrid(Ts=1.0, report_dt=1.0, duration=10.0)
    traj = run(Integrator(1.0), Recorder(1.0, a=1.0), Step(), grid, -10, 10, y_bound=3.5)
    assert traj.diverged and "y_bound" in traj.stop_reason and "step 3" in traj.stop_reason
    assert traj.n_valid == 4 and traj.y[:4] == pytest.approx([1, 2, 3, 4]) and np.isnan(traj.y[4:]).all()
    m = tracking_metrics(traj, 0.0, -10, 10)
    assert m["sum_abs_e"] is None and m["rms_e"] is None


def test_non_finite_control_stops_the_run():
    grid = TimeGrid(Ts=1.0, report_dt=1.0, duration=10.0)
    traj = run(Integrator(1.0), Recorder(1.0, blow_up_at=2), Step(), grid, -10, 10, 1e9)
    assert traj.diverged and "non-finite control" in traj.stop_reason and traj.n_valid == 2


def test_metrics_by_hand():
    grid = TimeGrid(Ts=0.1, report_dt=0.1, duration=2 * np.pi / 30 * 2)
    ref = Sine(12.0, 30.0)
    traj = run(Integrator(0.1), Recorder(0.1, a=0.0), ref, grid, -1, 1, 1e9)  # y = 0
    m = tracking_metrics(traj, ref.period, -1, 1)
    r = ref(traj.t)
    after = traj.t > ref.period
    assert m["sum_abs_e"] == pytest.approx(np.sum(np.abs(r)))
    assert m["rms_e"] == pytest.approx(np.sqrt(np.mean(r[after] ** 2)))
    assert m["max_abs_e_after_first_period"] == pytest.approx(np.max(np.abs(r[after])))


def test_the_noise_free_output_is_the_plant_driven_by_the_same_inputs_without_noise():
    """With measurement noise the loop records the output before it: the same applied inputs on the same plant
    without noise give it exactly; the noise is the difference, of its standard deviation."""
    ref = Sine(amplitude=12.0, omega=30.0)
    noisy = BuckConverter(1e-4, noise_std=0.05, seed=3)
    traj = simulate(noisy, QuasiStaticInverse(1e-4, BuckConverter(1e-4), ref), ref, 0.05)
    clean = BuckConverter(1e-4)
    clean.reset()
    y_clean = np.array([clean.step(u) for u in traj.u])
    np.testing.assert_allclose(traj.y_noise_free, y_clean, rtol=0, atol=1e-12)
    assert np.std(traj.y - traj.y_noise_free) == pytest.approx(0.05, rel=0.1)
    m = noise_free_metrics(traj, None)
    assert m["sum_abs_e_noise_free"] == pytest.approx(np.abs(traj.r - y_clean).sum())
    quiet = simulate(BuckConverter(1e-4), QuasiStaticInverse(1e-4, BuckConverter(1e-4), ref), ref, 0.01)
    assert quiet.y_noise_free is None and "y_noise_free" not in quiet.arrays() and noise_free_metrics(quiet, None) == {}
