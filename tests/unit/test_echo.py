"""The echo `zeta y(t - tau(t))` a model carries (`narmax_ctrl.echo`) and its online filter."""

import numpy as np
import pytest

from narmax_ctrl.echo import DelaySchedule, Echo, estimate_zeta
from narmax_ctrl.online.echo import EchoFilter
from narmax_ctrl.plants import BuckConverter

Ts = 1e-4
SCHEDULE = DelaySchedule(1e-2, 1e-2, 10.0)  # the buck converter's tau(t) = 1e-2 (1 + sin 10t)


def test_schedule_refuses_a_negative_delay_and_non_finite_values():
    with pytest.raises(ValueError, match="tau0 >= \\|tau1\\|"):
        DelaySchedule(1e-3, 2e-3, 1.0)
    with pytest.raises(ValueError, match="finite"):
        DelaySchedule(float("nan"))
    with pytest.raises(ValueError, match="zeta"):
        Echo(1.0, SCHEDULE, Ts)


def test_the_plants_schedule_is_its_delay():
    plant = BuckConverter(Ts)
    t = np.linspace(0, 1, 101)
    assert np.allclose(plant.output_delay()(t), [plant.tau(x) for x in t], rtol=1e-12, atol=0)
    assert BuckConverter(Ts, delay=False).output_delay() is None


def test_taps_interpolate_between_the_samples_around_the_delay():
    """`y(t - tau)` of a linear ramp is exact under linear interpolation: `y_i - tau / Ts`."""
    echo = Echo(0.1, SCHEDULE, Ts)
    n = 2000
    t = (np.arange(n) + 1) * Ts
    y = np.arange(n, dtype=float)
    e = echo.echoes(y, t)
    ok = ~np.isnan(e)
    assert ok[echo.span :].all() and not ok[0]
    assert np.allclose(e[ok], (y - SCHEDULE(t) / Ts)[ok], atol=1e-9)


@pytest.mark.parametrize("free", [False, True])
def test_outputs_undo_remove(free):
    """The outputs the exact undelayed signal gives are the record itself, one-step or in free run."""
    rng = np.random.default_rng(0)
    echo = Echo(0.3, SCHEDULE, Ts)
    n = 3000
    t = (np.arange(n) + 1) * Ts
    y = np.cumsum(rng.normal(size=n))
    rows = np.arange(echo.span, n)
    w = echo.remove(y, t)
    assert np.allclose(echo.outputs(w[rows], y, t, rows, free), y[rows], atol=1e-9)


def test_the_undelayed_output_of_the_plant_is_its_state_output():
    """`remove` with the plant's zeta recovers `c(R)^T x` from the sampled output: the error of
    interpolating between samples, a small fraction of the echo itself."""
    plant = BuckConverter(Ts)
    u = 0.3 + 0.1 * np.sign(np.sin(np.arange(6000) * Ts * 2 * np.pi * 40))
    sim = plant.simulate(u)
    w_true = np.array([plant.output_map(plant.load(ti)) @ xi for ti, xi in zip(sim.t, sim.x, strict=True)])
    echo = Echo(plant.zeta, plant.output_delay(), Ts)
    w = echo.remove(sim.y, sim.t)
    ok = slice(echo.span, None)
    err, echo_size = np.abs(w[ok] - w_true[ok]), np.abs(sim.y[ok] - w_true[ok])
    # 0.0025 here; with the samples taken one period early (y_k at t_k) 0.004, without the echo 1
    assert np.sqrt(np.mean(err**2)) < 0.003 * np.sqrt(np.mean(echo_size**2))


def test_estimate_zeta_recovers_it_from_an_exact_model_class():
    """Data from a linear second-order core plus the echo: the least squares is exact."""
    rng = np.random.default_rng(1)
    n, zeta = 6000, 0.17
    t = (np.arange(n) + 1) * Ts
    u = rng.normal(size=n)
    echo = Echo(zeta, SCHEDULE, Ts)
    y, w = np.zeros(n), np.zeros(n)
    for i in range(2, n):
        w[i] = 1.5 * w[i - 1] - 0.7 * w[i - 2] + 0.5 * u[i] + 0.2 * u[i - 1] + 0.1
        y[i] = echo.outputs(w[i : i + 1], y, t, np.array([i]), free=True)[0]
    rows = np.arange(n)
    assert estimate_zeta(u, y, t, SCHEDULE, Ts, (0, 1), (1, 2), rows) == pytest.approx(zeta, abs=1e-8)
    with pytest.raises(ValueError, match="too few samples"):
        estimate_zeta(u, y, t, SCHEDULE, Ts, (0, 1), (1, 2), rows[:250])


def test_filter_matches_the_offline_transform():
    """Online, sample by sample: `observe` gives the offline `w` of each measured output, `target` of the
    next output the `w` it needs, and `output` maps that `w` back to the output."""
    rng = np.random.default_rng(2)
    echo = Echo(0.1, SCHEDULE, Ts)
    n = 1500
    y = np.concatenate(([0.0], np.cumsum(rng.normal(size=n - 1))))  # y[k]: measured at t_k = k Ts
    t = np.arange(n) * Ts
    w = echo.remove(y, t)  # the plant's convention before t = 0: zero, as the filter's history
    f = EchoFilter(echo)
    for k in range(n - 1):
        w_k = f.observe(t[k], y[k])
        if k >= echo.span:
            assert w_k == pytest.approx(w[k], abs=1e-9)
            assert f.target(t[k + 1], y[k + 1]) == pytest.approx(w[k + 1], abs=1e-9)
            assert f.output(t[k + 1], w[k + 1]) == pytest.approx(y[k + 1], abs=1e-9)
    f.reset()
    assert not f.h.any()
