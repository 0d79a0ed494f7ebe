"""Validation statistics against independent expectations: analytic correlations, direct formulas."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from matplotlib.figure import Figure

from narmax_ctrl.correlation import (
    TESTS,
    chance_limit,
    correlated_limits,
    correlation_figure,
    correlation_tests,
    spike_band,
)
from narmax_ctrl.validation import blocked_folds, fit_percent, nrmse, report_to_json, validation_report

N = 5000
TOL = 0.04  # sampling error of a correlation estimate at N = 5000 is about 0.015


def _white(seed: int, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=n), rng.normal(size=n)


def _at(result: dict, lag: int) -> float:
    return float(result["values"][list(result["lags"]).index(lag)])


# --- NRMSE and fit ---------------------------------------------------------------------------------------------


def test_perfect_model() -> None:
    y = np.sin(np.linspace(0, 10, 200))
    assert nrmse(y, y) == 0.0
    assert fit_percent(y, y) == 100.0


def test_mean_predictor() -> None:
    y = np.random.default_rng(1).normal(3.0, 2.0, 500)
    assert nrmse(y, np.full_like(y, y.mean())) == pytest.approx(1.0, abs=1e-12)
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-10)


def test_nrmse_is_the_norm_ratio_of_matlab_compare() -> None:
    rng = np.random.default_rng(2)
    y = rng.normal(size=300)
    yhat = y + 0.3 * rng.normal(size=300)
    ratio = np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())
    assert nrmse(y, yhat) == pytest.approx(ratio, rel=1e-12)
    assert fit_percent(y, yhat) == pytest.approx(100 * (1 - ratio), rel=1e-12)


def test_nrmse_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="constant"):
        nrmse(np.ones(10), np.zeros(10))
    with pytest.raises(ValueError, match="same length"):
        nrmse(np.ones(10), np.zeros(9))


# --- correlation tests -----------------------------------------------------------------------------------------


def test_hand_computed_correlations() -> None:
    rng = np.random.default_rng(3)
    u = 2.0 + rng.normal(size=400)
    e = 0.1 + rng.normal(size=400)
    tests = correlation_tests(u, e, max_lag=5)["tests"]
    uc, ec = u - u.mean(), e - e.mean()
    norm = np.sqrt(np.sum(ec**2) * np.sum(uc**2))
    assert _at(tests["phi_ue"], 3) == pytest.approx(np.sum(ec[3:] * uc[:-3]) / norm, rel=1e-12)
    assert _at(tests["phi_ue"], -2) == pytest.approx(np.sum(ec[:-2] * uc[2:]) / norm, rel=1e-12)
    assert _at(tests["phi_ee"], 0) == pytest.approx(1.0, rel=1e-12)
    assert _at(tests["phi_ee"], 4) == pytest.approx(np.sum(ec[4:] * ec[:-4]) / np.sum(ec**2), rel=1e-12)
    # phi_e(eu)(2) = corr(e_k, e_{k-3} u_{k-3}); the product has its mean removed
    p = ec * uc - np.mean(ec * uc)
    assert _at(tests["phi_e_eu"], 2) == pytest.approx(
        np.sum(ec[3:] * p[:-3]) / np.sqrt(np.sum(ec**2) * np.sum(p**2)), rel=1e-12
    )
    # phi_u2'e2(1) with both squares mean-removed
    u2, e2 = uc**2 - np.mean(uc**2), ec**2 - np.mean(ec**2)
    assert _at(tests["phi_u2e2"], 1) == pytest.approx(
        np.sum(e2[1:] * u2[:-1]) / np.sqrt(np.sum(e2**2) * np.sum(u2**2)), rel=1e-12
    )
    # the same through numpy's correlate: full mode puts lag tau of sum_k a_k b_{k-tau} at index n - 1 + tau
    full = np.correlate(ec, uc, mode="full") / norm
    np.testing.assert_allclose(tests["phi_ue"]["values"], full[399 - 5 : 399 + 6], rtol=1e-10)


def test_lags_and_band() -> None:
    u, e = _white(4, 1000)
    c = correlation_tests(u, e, max_lag=7)
    assert c["band"] == pytest.approx(1.96 / np.sqrt(1000))
    assert list(c["tests"]) == list(TESTS)
    assert list(c["tests"]["phi_ee"]["lags"]) == list(range(8))
    assert list(c["tests"]["phi_e_eu"]["lags"]) == list(range(8))
    assert list(c["tests"]["phi_ue"]["lags"]) == list(range(-7, 8))


def test_white_residuals_pass() -> None:
    u, e = _white(0)
    c = correlation_tests(u, e)
    for key, t in c["tests"].items():
        assert t["passed"], key
        assert t["fraction_inside"] >= 0.9, key
    assert c["passed"]


def test_white_residuals_are_95_percent_inside_on_average() -> None:
    """The band is calibrated: over seeds, about 95 % of the values of white residuals lie inside."""
    fractions = {key: [] for key in TESTS}
    all_passed = 0
    for seed in range(20):
        u, e = _white(100 + seed)
        c = correlation_tests(u, e)
        all_passed += c["passed"]
        for key, t in c["tests"].items():
            fractions[key].append(t["fraction_inside"])
    for key, f in fractions.items():
        assert 0.92 <= np.mean(f) <= 0.98, key
    assert all_passed >= 17  # about 96 % of white records pass all five tests (the verdict's level is 5 %)


def test_passed_and_the_fraction_rule() -> None:
    u, e = _white(5)
    c = correlation_tests(u, e, max_lag=20)
    for key, t in c["tests"].items():
        m = 20 if key == "phi_ee" else t["values"].size
        assert t["passed_fraction_rule"] == (t["fraction_inside"] >= 0.95)
        assert t["n_outside"] == round((1 - t["fraction_inside"]) * m)
        if key in ("phi_ee", "phi_e_eu"):  # white under the null: the binomial limits
            assert (t["count_limit"], t["spike_limit"]) == (chance_limit(m), spike_band(m, N))
        assert t["passed"] == (t["n_outside"] <= t["count_limit"] and t["max_abs"] <= t["spike_limit"])
    assert correlation_tests(u, e, min_fraction_inside=0.0)["tests"]["phi_ee"]["passed_fraction_rule"]


def test_chance_limit_and_spike_band() -> None:
    # Binomial(20, 0.05): P(X <= 2) = 0.925, P(X <= 3) = 0.984, P(X <= 4) = 0.9974
    assert chance_limit(20, level=0.95) == 3 and chance_limit(20) == 4  # the default level is 0.995
    assert chance_limit(41, level=0.95) == 5 and chance_limit(41) == 6  # P(X <= 5) = 0.984, P(X <= 6) = 0.9961
    assert chance_limit(1, level=0.95) == 0 and chance_limit(1) == 1
    assert spike_band(1, 100, level=0.05) == pytest.approx(1.959964 / 10, rel=1e-6)
    assert spike_band(41, N) > 1.96 / np.sqrt(N)


def _held_levels(seed: int, n: int = N, hold: int = 50) -> np.ndarray:
    """A slow input: uniform levels held for `hold` samples (as the identification input's slow blocks)."""
    return np.repeat(np.random.default_rng(seed).uniform(-1.0, 1.0, n // hold + 1), hold)[:n]


def test_correlated_limits_of_a_white_signal_are_the_binomial_ones() -> None:
    x = np.random.default_rng(11).normal(size=N)
    count, spike = correlated_limits(x - x.mean(), np.arange(-20, 21), N)
    assert abs(count - chance_limit(41)) <= 1
    assert spike == pytest.approx(spike_band(41, N), rel=0.03)


def test_input_tests_keep_their_false_alarm_rate_on_a_slow_input() -> None:
    """With held input levels the values at neighbouring lags move together. White residuals must still
    pass each input test about 99 % of the time; limits that take the values as independent fail them
    far more often."""
    keys = ("phi_ue", "phi_u2e", "phi_u2e2")
    failed, failed_independent = dict.fromkeys(keys, 0), dict.fromkeys(keys, 0)
    for seed in range(100):
        c = correlation_tests(_held_levels(seed), np.random.default_rng(1000 + seed).normal(size=N))
        for key in keys:
            t = c["tests"][key]
            m = t["values"].size
            failed[key] += not t["passed"]
            failed_independent[key] += not (t["n_outside"] <= chance_limit(m) and t["max_abs"] <= spike_band(m, N))
            assert t["count_limit"] > chance_limit(m), key  # more values may be outside at once
    assert max(failed.values()) <= 5, failed  # expected: 1 in 100 per test
    assert sum(failed_independent.values()) >= 3 * max(sum(failed.values()), 3), failed_independent


def test_a_small_input_term_still_fails_phi_ue_on_a_slow_input() -> None:
    u = _held_levels(3)
    e = np.random.default_rng(4).normal(size=N)
    e[1:] += 0.15 * u[:-1]  # correlation about 0.15 * 0.58 / 1.01 = 0.086 at every lag of the slow input
    ue = correlation_tests(u, e)["tests"]["phi_ue"]
    assert not ue["passed"] and _at(ue, 1) == pytest.approx(0.086, abs=TOL)


def test_ar1_residuals_fail_phi_ee() -> None:
    rng = np.random.default_rng(6)
    w = rng.normal(size=N)
    e = np.empty(N)
    e[0] = w[0]
    for k in range(1, N):
        e[k] = 0.8 * e[k - 1] + w[k]
    c = correlation_tests(rng.normal(size=N), e)
    ee = c["tests"]["phi_ee"]
    assert not ee["passed"] and not ee["inside"]
    assert _at(ee, 1) == pytest.approx(0.8, abs=TOL)  # the AR(1) autocorrelation is a^tau
    assert _at(ee, 2) == pytest.approx(0.64, abs=TOL)


def test_linear_input_term_fails_phi_ue() -> None:
    u, w = _white(7)
    e = w.copy()
    e[1:] += 0.5 * u[:-1]
    ue = correlation_tests(u, e)["tests"]["phi_ue"]
    assert not ue["passed"]
    assert _at(ue, 1) == pytest.approx(0.5 / np.sqrt(1.25), abs=TOL)  # cov 0.5, var e 1.25, var u 1
    assert abs(_at(ue, 0)) < ue["band"] * 2
    assert ue["max_abs"] == pytest.approx(_at(ue, 1))


def test_quadratic_input_term_fails_phi_u2e() -> None:
    u, w = _white(8)
    e = w.copy()
    e[1:] += 0.5 * (u[:-1] ** 2 - 1.0)
    tests = correlation_tests(u, e)["tests"]
    u2e = tests["phi_u2e"]
    assert not u2e["passed"]
    assert u2e["passed_fraction_rule"]  # a single large value: 40 of 41 inside is 97.6 %
    # cov(e_k, u'^2_{k-1}) = 0.5 var(u^2) = 1; var e = 1 + 0.25 * 2; var u^2 = 2
    assert _at(u2e, 1) == pytest.approx(1.0 / np.sqrt(1.5 * 2.0), abs=TOL)
    assert tests["phi_ue"]["passed"]  # E[u^3] = 0: the linear test does not see it


def test_residual_input_product_fails_phi_e_eu_but_not_phi_ee() -> None:
    u, w = _white(9)
    e = w.copy()
    e[1:] += 0.5 * w[:-1] * u[:-1]
    tests = correlation_tests(u, e)["tests"]
    # cov(e_k, (e u)_{k-1}) = 0.5; var e = 1.25; var (e u) = 1.25
    assert _at(tests["phi_e_eu"], 0) == pytest.approx(0.4, abs=TOL)
    assert not tests["phi_e_eu"]["passed"]
    assert tests["phi_ee"]["passed"]  # e is white: only the higher-order test sees the term


def test_correlation_refuses_bad_input() -> None:
    u, e = _white(10, 100)
    with pytest.raises(ValueError, match="same length"):
        correlation_tests(u, e[:-1])
    with pytest.raises(ValueError, match="max_lag"):
        correlation_tests(u, e, max_lag=0)
    with pytest.raises(ValueError, match="too few"):
        correlation_tests(u[:30], e[:30], max_lag=20)
    with pytest.raises(ValueError, match="constant"):
        correlation_tests(u, np.zeros(100))


# --- report and figure -----------------------------------------------------------------------------------------


def _report() -> tuple[dict, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    u = rng.normal(size=2000)
    y = np.convolve(u, [0.0, 1.0, 0.5], mode="full")[:2000] + 0.1 * rng.normal(size=2000)
    one = y - 0.1 * rng.normal(size=2000)
    free = y - 0.3 * rng.normal(size=2000)
    return validation_report(u, y, free, one, max_lag=10), y, one


def test_validation_report() -> None:
    rep, y, one = _report()
    assert set(rep) == {
        "free_run_nrmse",
        "one_step_nrmse",
        "fit_percent",
        "one_step_fit_percent",
        "n_samples",
        "residuals",
        "correlation",
    }
    assert rep["n_samples"] == 2000
    assert rep["one_step_nrmse"] == pytest.approx(nrmse(y, one))
    assert rep["fit_percent"] == pytest.approx(100 * (1 - rep["free_run_nrmse"]))
    assert rep["one_step_fit_percent"] == pytest.approx(100 * (1 - rep["one_step_nrmse"]))
    assert rep["free_run_nrmse"] > rep["one_step_nrmse"]
    assert rep["correlation"]["max_lag"] == 10
    # the correlation tests are those of the one-step residuals
    ref = correlation_tests(np.random.default_rng(11).normal(size=2000), y - one, max_lag=10)
    np.testing.assert_allclose(rep["correlation"]["tests"]["phi_ue"]["values"], ref["tests"]["phi_ue"]["values"])
    json.dumps(report_to_json(rep))


def test_validation_report_tests_the_residuals_it_is_told() -> None:
    rng = np.random.default_rng(12)
    u, y = rng.normal(size=500), rng.normal(size=500)
    free, one = y + 0.5 * rng.normal(size=500), y + 0.1 * rng.normal(size=500)
    for residuals, yhat in (("one_step", one), ("free_run", free)):
        r = validation_report(u, y, free, one, residuals=residuals)
        want = correlation_tests(u, y - yhat)["tests"]["phi_ee"]["values"]
        assert r["residuals"] == residuals
        np.testing.assert_array_equal(r["correlation"]["tests"]["phi_ee"]["values"], want)
    with pytest.raises(ValueError, match="residuals"):
        validation_report(u, y, free, one, residuals="both")


def test_correlation_figure() -> None:
    rep, _, _ = _report()
    fig = correlation_figure(rep)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == len(TESTS)
    for ax, (key, t) in zip(fig.axes, rep["correlation"]["tests"].items(), strict=True):
        assert ("passed" if t["passed"] else "failed") in ax.get_title()
        assert TESTS[key] in ax.get_title()
    fig.savefig(io.BytesIO(), format="png")  # renders without pyplot
    assert len(correlation_figure(rep["correlation"]).axes) == len(TESTS)


@pytest.mark.parametrize(("n", "folds"), [(1001, 5), (100, 3), (57, 7)])
def test_blocked_folds_test_every_block_once_and_keep_the_parts_apart(n, folds):
    """Each fold's parts cover the record once between them; every sample is tested in exactly one fold;
    the validation block comes just before the test block (cyclically); five folds give 60 / 20 / 20."""
    tested = np.zeros(n, dtype=int)
    for f in blocked_folds(n, folds):
        cover = np.zeros(n, dtype=int)
        for b in (*f["train"], f["val"], f["test"]):
            cover[b] += 1
        assert (cover == 1).all()
        tested[f["test"]] += 1
        assert f["val"].stop % n == f["test"].start and len(f["train"]) == folds - 2
        assert [b.start for b in f["train"]] == sorted(b.start for b in f["train"])
    assert (tested == 1).all()
    f = blocked_folds(1000, 5)[4]
    assert (sum(b.stop - b.start for b in f["train"]), f["val"].stop - f["val"].start) == (600, 200)


def test_blocked_folds_refuse_too_few_folds_or_samples():
    with pytest.raises(ValueError, match=">= 3"):
        blocked_folds(100, 2)
    with pytest.raises(ValueError, match="cannot be cut"):
        blocked_folds(4, 5)
