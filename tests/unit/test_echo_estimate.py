"""`model.echo: estimate` (`offline.echo_estimate`): the echo of eq. (1b) found from the input and output alone."""

import math

import numpy as np
import pytest
from support import compose

from narmax_ctrl.config import EchoEstimateCfg
from narmax_ctrl.echo import DelaySchedule, Echo, estimate_zeta
from narmax_ctrl.offline import cache, echo_estimate
from narmax_ctrl.offline.echo_estimate import Lagged, free_run_gain, free_run_nrmse
from narmax_ctrl.offline.identification import identification_data
from narmax_ctrl.plants import BuckConverter

Ts = 1e-4
LAGS = (0, 1, 2, 3), (1, 2)  # model.echo_u_lags, echo_y_lags (the schema's defaults)


@pytest.fixture(scope="module")
def excitation() -> np.ndarray:
    """The default offline stage's excitation of the paper's converter (its blocks of fast and slow held
    levels, `identification_data`), seed 0: the input the estimate sees in train-offline."""
    cfg = compose("train_offline", "seed=0")
    plant, reference, s = cache.objects(cfg)
    return identification_data(plant, reference, s, np.random.default_rng(0)).u


def run(u: np.ndarray, y: np.ndarray) -> echo_estimate.EchoEstimate:
    """The estimate from the record alone (the plant object is never seen), fitted on the first 60 %, judged on
    the next 20 %."""
    n = len(y)
    t = (np.arange(n) + 1) * Ts
    fit, check = np.arange(int(0.6 * n)), np.arange(int(0.6 * n), int(0.8 * n))
    return echo_estimate.estimate(u, y, t, Ts, fit, check, *LAGS, EchoEstimateCfg())


def buck_record(u: np.ndarray, **kw) -> tuple[np.ndarray, np.ndarray, BuckConverter]:
    """The converter of `kw` driven by `u`, from rest."""
    plant = BuckConverter(Ts, **kw)
    return u, plant.simulate(u).y, plant


def schedule_rms_samples(found: DelaySchedule, true: DelaySchedule, n: int) -> float:
    """The RMS difference of two schedules over the record, in samples."""
    t = (np.arange(n) + 1) * Ts
    return float(np.sqrt(np.mean((found(t) - true(t)) ** 2)) / Ts)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"tau0": 6e-3, "tau_omega": 16.0, "zeta": 0.2},
        {"tau0": 4e-3, "tau_omega": 25.0, "zeta": 0.15},
        {"tau0": 5e-3, "tau_omega": 7.0, "zeta": 0.15},
    ],
    ids=["paper", "another-law", "fast-law", "slow-law"],
)
def test_the_buck_converters_hidden_schedule_is_recovered(excitation, kw):
    """The paper's converter (and two with other delay laws and gains), its schedule never asked for: the
    delay within 2 samples RMS over the record, the gain within 5 % of the plant's, and within 2 % of the
    same estimate (`estimate_zeta`) given the plant's true schedule."""
    u, y, plant = buck_record(excitation, **kw)
    est = run(u, y)
    assert est.echo is not None and est.report["found"]
    assert schedule_rms_samples(est.echo.schedule, plant.output_delay(), len(y)) < 2.0
    assert est.echo.zeta == pytest.approx(plant.zeta, rel=0.05)
    n = len(y)
    rows = np.arange(int(0.6 * n))
    t = (np.arange(n) + 1) * Ts
    zeta_true_schedule = estimate_zeta(u, y, t, plant.output_delay(), Ts, *LAGS, rows)
    assert est.echo.zeta == pytest.approx(zeta_true_schedule, rel=0.02)
    assert max(est.report["improvement"], est.report["free_run_improvement"]) >= EchoEstimateCfg().min_gain


def test_a_fixed_delay_is_recovered():
    """A linear second-order core with an echo 40 samples back: a fixed delay, its gain."""
    rng = np.random.default_rng(3)
    n, zeta, schedule = 8000, 0.2, DelaySchedule(40 * Ts)
    t = (np.arange(n) + 1) * Ts
    u = np.repeat(rng.normal(size=n // 4), 4)
    echo = Echo(zeta, schedule, Ts)
    y, w = np.zeros(n), np.zeros(n)
    for i in range(2, n):
        w[i] = 1.5 * w[i - 1] - 0.7 * w[i - 2] + 0.5 * u[i] + 0.2 * u[i - 1]
        y[i] = echo.outputs(w[i : i + 1], y, t, np.array([i]), free=True)[0]
    est = run(u, y)
    assert est.echo is not None
    assert est.echo.schedule.tau1 == 0.0 and est.echo.schedule.tau0 / Ts == pytest.approx(40, abs=0.5)
    assert est.echo.zeta == pytest.approx(zeta, rel=0.05)


@pytest.mark.parametrize("kw", [{"delay": False}, {"delay": False, "uncertainty": False}], ids=["drift", "nominal"])
def test_a_plant_without_an_echo_answers_none(excitation, kw):
    u, y, _ = buck_record(excitation, **kw)
    est = run(u, y)
    assert est.echo is None and not est.report["found"]
    assert est.report["improvement"] < EchoEstimateCfg().min_gain


def test_a_record_with_measurement_noise_still_gives_the_schedule(excitation):
    """0.02 V of measurement noise on the paper's converter."""
    u, y, plant = buck_record(excitation, noise_std=0.02, seed=5)
    est = run(u, y)
    assert est.echo is not None
    assert schedule_rms_samples(est.echo.schedule, plant.output_delay(), len(y)) < 2.0
    assert est.echo.zeta == pytest.approx(plant.zeta, rel=0.05)


def test_a_periodic_law_is_found_through_a_track_of_mostly_misses():
    """`law_starts` on a delay track whose windows hit the law `60 (1 + sin(16 t + 0.3))` samples only one time
    in three (the others locked anywhere in the scanned range): the law, to a fraction of a sample."""
    rng = np.random.default_rng(1)
    t = np.linspace(0.07, 1.2, 180)
    law = 60.0 * (1.0 + np.sin(16.0 * t + 0.3))
    hit = rng.random(t.size) < 1 / 3
    d = np.where(hit, np.round(law), rng.integers(9, 600, t.size)).astype(float)
    w = rng.uniform(0.5, 1.0, t.size)
    best = echo_estimate.law_starts(t, d, w, 1.2, EchoEstimateCfg())[0]
    found = best[0] * (1.0 + best[1] * np.sin(best[2] * t + best[3]))
    assert np.sqrt(np.mean((found - law) ** 2)) < 0.5


def test_the_free_run_gain_of_runs_that_diverge():
    """The echo's free run against the black-box one: a diverging run with the echo is never kept, one
    without it loses to any finite run."""
    assert free_run_gain(0.05, 0.02) == pytest.approx(0.6)
    assert free_run_gain(math.inf, 0.02) == 1.0
    assert free_run_gain(0.05, math.inf) == -math.inf and free_run_gain(math.inf, math.inf) == -math.inf


def test_a_free_run_that_leaves_the_record_is_infinite():
    """The ARX run from the record's samples: exact where the record is in its class; where it is fitted on
    an unstable stretch (an output coefficient of 1.2) and run over a stable one, it leaves the record."""
    rng = np.random.default_rng(0)
    n, m = 330, 30
    u, y = rng.normal(size=n), np.zeros(n)
    for i in range(1, n):
        y[i] = (1.2 if i < m else 0.5) * y[i - 1] + u[i] + 0.3
    rec = Lagged(u, y, np.arange(n) * Ts, Ts, (0,), (1,))
    stable = np.arange(m + 1, n)
    assert free_run_nrmse(rec, stable, stable, None) < 1e-9
    assert free_run_nrmse(rec, np.arange(1, m), stable, None) == math.inf


def test_a_noise_free_record_without_an_echo_answers_none():
    """A linear second-order plant, no echo, no noise: the residuals are near rounding, so any candidate
    lowers them by a large fraction; the gain it gets (about 1e-16) says there is none."""
    rng = np.random.default_rng(1)
    n = 6000
    u, y = np.repeat(rng.normal(size=n // 20), 20), np.zeros(n)
    for i in range(2, n):
        y[i] = 1.5 * y[i - 1] - 0.7 * y[i - 2] + 0.5 * u[i] + 0.2 * u[i - 1]
    est = run(u, y)
    assert est.echo is None and not est.report["found"]
