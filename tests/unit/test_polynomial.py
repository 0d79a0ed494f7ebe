"""The polynomial NARMAX model: structure selection (FROLS), extended least squares, the model's
free run and one-step predictor, its closed-form Jacobians, checkpoints and the C step."""

import dataclasses

import numpy as np
import pytest
import torch
from test_export_c import lockstep

from narmax_ctrl import checkpoint, data, export_c
from narmax_ctrl.config import PolyCfg
from narmax_ctrl.models import FuzzyController, PolyNarx, kinds, one_step
from narmax_ctrl.models.kinds import from_structure
from narmax_ctrl.models.polynomial import features, free_run_poly, free_runs, term_index
from narmax_ctrl.offline import estimation, structure, zeros
from narmax_ctrl.offline.identification import split_parts
from narmax_ctrl.online import AdaptivePredictive, Case3Settings
from narmax_ctrl.online.jacobians import PolyJacobian
from narmax_ctrl.plants import BuckConverter


def simulate(n: int, rng: np.random.Generator, noise: float = 0.0, ma: float = 0.0,
             ma_u: float = 0.0) -> tuple[np.ndarray, ...]:  # fmt: skip
    """A known polynomial system: y_k = 0.5 y_{k-1} - 0.2 y_{k-2} + 0.8 u_k + 0.4 u_{k-1} y_{k-1} + v_k,
    v_k = e_k + (ma + ma_u u_k) e_{k-1} (white e of std `noise`)."""
    u = rng.uniform(-1, 1, n)
    e = noise * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):
        v = e[k] + (ma + ma_u * u[k]) * e[k - 1]
        y[k] = 0.5 * y[k - 1] - 0.2 * y[k - 2] + 0.8 * u[k] + 0.4 * u[k - 1] * y[k - 1] + v
    return u, y


def select(u, y, cfg):
    lags = data.Lags(tuple(range(cfg.max_u_lag + 1)), tuple(range(1, cfg.max_y_lag + 1)))
    X, Y, k = data.regressors(u, y, lags, 1.0, 1.0)
    return structure.select(X, Y, k, split_parts(len(k), [0.6, 0.2, 0.2]), u, y, lags, cfg, 1.0, 1.0)


def test_frols_finds_the_true_terms_and_coefficients():
    """Unconstrained (`max_zero=None`): the system's zero, -0.5 y_{k-1}, leaves 0.5 where |y| > 1."""
    u, y = simulate(3000, np.random.default_rng(0), noise=1e-3)
    model, report, _ = select(u, y, PolyCfg(degree=2, max_u_lag=2, max_y_lag=3, max_terms=12, max_zero=None))
    assert sorted(report["terms"]) == sorted(["y(k-1)", "y(k-2)", "u(k)", "u(k-1)*y(k-1)"])
    coef = dict(zip(report["terms"], model.theta.detach().numpy(), strict=True))
    for term, want in {"y(k-1)": 0.5, "y(k-2)": -0.2, "u(k)": 0.8, "u(k-1)*y(k-1)": 0.4}.items():
        assert coef[term] == pytest.approx(want, abs=2e-3)
    assert model.u_lags == (0, 1) and model.y_lags == (1, 2)  # lags no term uses are dropped


def test_extended_least_squares_removes_the_bias_of_coloured_noise():
    """With MA(1) noise, least squares on the true process terms is biased; ELS estimates the noise
    coefficient and unbiased process coefficients."""
    u, y = simulate(20000, np.random.default_rng(1), noise=0.3, ma=0.8)
    k = np.arange(2, len(y))
    Phi = np.column_stack([y[k - 1], y[k - 2], u[k], u[k - 1] * y[k - 1]])
    true = np.array([0.5, -0.2, 0.8, 0.4])
    ls = np.linalg.lstsq(Phi, y[k], rcond=None)[0]
    theta, c, _ = estimation.els(Phi, y[k], k, [1], 10)
    assert np.max(np.abs(ls - true)) > 0.1  # measured: 0.18 on y(k-1)
    assert np.max(np.abs(theta - true)) < 0.02
    assert c[0] == pytest.approx(0.8, abs=0.05)


def test_extended_least_squares_estimates_the_input_times_noise_terms():
    """Noise that enters as (0.6 + 0.5 u_k) e_{k-1}: ELS with `u_k` as the noise factor recovers both
    coefficients and the unbiased process part."""
    u, y = simulate(20000, np.random.default_rng(5), noise=0.3, ma=0.6, ma_u=0.5)
    k = np.arange(2, len(y))
    Phi = np.column_stack([y[k - 1], y[k - 2], u[k], u[k - 1] * y[k - 1]])
    theta, c, e = estimation.els(Phi, y[k], k, [1], 10, u[k][:, None])
    np.testing.assert_allclose(theta, [0.5, -0.2, 0.8, 0.4], atol=0.02)
    np.testing.assert_allclose(c, [0.6, 0.5], atol=0.05)
    assert np.std(e) == pytest.approx(0.3, rel=0.02)  # the residuals are the white innovations


def test_selection_with_the_noise_part_out_keeps_the_true_terms():
    """`noise_passes`: the selections after the first run on data with the noise columns projected out;
    on MA(1)-coloured noise they still find the system's four terms, with unbiased coefficients."""
    u, y = simulate(6000, np.random.default_rng(0), noise=0.3, ma=0.8)
    cfg = PolyCfg(degree=2, max_u_lag=2, max_y_lag=4, max_terms=12, max_zero=None, noise_lags=[1], noise_passes=2)
    model, report, _ = select(u, y, cfg)
    assert sorted(report["terms"]) == sorted(["y(k-1)", "y(k-2)", "u(k)", "u(k-1)*y(k-1)"])
    coef = dict(zip(report["terms"], model.theta.detach().numpy(), strict=True))
    for term, want in {"y(k-1)": 0.5, "y(k-2)": -0.2, "u(k)": 0.8, "u(k-1)*y(k-1)": 0.4}.items():
        assert coef[term] == pytest.approx(want, abs=0.03)
    assert report["noise"][0] == pytest.approx(0.8, abs=0.05)


def output_noise_record(n: int, seed: int, noise: float) -> tuple[np.ndarray, np.ndarray]:
    """The known system without equation noise, white sensor noise of std `noise` on its output."""
    u, w = simulate(n, np.random.default_rng(seed))
    return u, w + noise * np.random.default_rng(seed + 1).standard_normal(n)


def test_output_error_removes_the_bias_of_sensor_noise():
    """Sensor noise enters the lagged outputs: equation-error least squares on the true terms is biased,
    the free-run (output-error) estimate is not."""
    u, y = output_noise_record(6000, 2, 0.2)  # the noise-free output's std is 0.56
    k = np.arange(2, len(y))
    true = np.array([0.5, -0.2, 0.8, 0.4])
    ls = np.linalg.lstsq(np.column_stack([y[k - 1], y[k - 2], u[k], u[k - 1] * y[k - 1]]), y[k], rcond=None)[0]
    index = term_index([[2], [3], [0], [1, 2]], 4)  # the same terms over the columns u_k, u_{k-1}, y_{k-1}, y_{k-2}
    theta = estimation.output_error(ls, index, u, y, k, data.Lags((0, 1), (1, 2)), 1.0, 1.0, 30)
    assert np.max(np.abs(ls - true)) > 0.05  # measured: 0.076 on y(k-1)
    assert np.max(np.abs(theta - true)) < 0.01


def test_selection_with_output_error_gives_an_output_error_model():
    u, y = output_noise_record(3000, 2, 0.2)
    cfg = PolyCfg(degree=2, max_u_lag=1, max_y_lag=2, max_terms=6, max_zero=None, noise_lags=[], output_error=True)
    model, report, _ = select(u, y, cfg)
    assert model.output_error and report["output_error"] and not model.noise_lags
    assert report["val_free_run_nrmse_output_error"] <= report["val_free_run_nrmse_ls"]
    assert from_structure(model.structure()).output_error  # the checkpoint keeps it
    assert "output_error" not in small_model().structure()  # absent otherwise: older checkpoints still match
    with pytest.raises(ValueError, match="no noise terms"):
        PolyNarx((0,), (1,), [[0], [1]], noise_lags=(1,), output_error=True)


def test_output_error_keeps_the_model_within_max_zero_where_the_plant_is_not():
    """A linear plant whose input zero, 0.8, lies beyond the bound 0.7, with sensor noise: the unconstrained
    refinement finds it (so the denoised selection runs), and the chosen model's zeros, the roots of
    b0 z^2 + b1 z + b2 from its coefficients, are within the bound."""
    rng = np.random.default_rng(3)
    u = rng.uniform(-1, 1, 4000)
    w = np.zeros_like(u)
    for k in range(2, len(u)):
        w[k] = 1.2 * w[k - 1] - 0.5 * w[k - 2] + u[k] - 0.8 * u[k - 1]
    y = w + 0.05 * np.std(w) * rng.standard_normal(len(u))
    cfg = PolyCfg(degree=1, max_u_lag=2, max_y_lag=3, max_terms=6, noise_lags=[], output_error=True, max_zero=0.7,
                  output_error_step=2)  # fmt: skip
    model, report, _ = select(u, y, cfg)
    by_size = report["val_free_run_nrmse_output_error_by_size"]
    assert not by_size["unconstrained 6"]["within_max_zero"]  # the plant's own zero
    assert any(name.startswith("denoised") for name in by_size)
    coef = dict(zip(report["terms"], model.theta.detach().numpy(), strict=True))
    b = [coef.get(t, 0.0) for t in ("u(k)", "u(k-1)", "u(k-2)")]
    assert report["output_error"] and np.abs(np.roots(b)).max() < 0.7
    assert np.abs(np.roots(b)).max() == pytest.approx(report["input_zero_max"], abs=1e-9)


def test_output_error_is_off_whatever_the_plant_declares():
    """The stage reads nothing of the plant's noise: output error is off unless asked for, on a noisy plant too."""
    from narmax_ctrl.build import reference
    from narmax_ctrl.config import ReferenceCfg
    from narmax_ctrl.offline import OfflineSettings
    from narmax_ctrl.offline.prepare import resolved

    def flag(noise: float, value: bool) -> bool:
        s = OfflineSettings()
        s = dataclasses.replace(s, model=dataclasses.replace(s.model, poly=PolyCfg(output_error=value)))
        return resolved(s, BuckConverter(noise_std=noise), reference(ReferenceCfg())).model.poly.output_error

    assert PolyCfg().output_error is False
    assert flag(0.02, False) is False and flag(0.0, True) is True and flag(0.02, True) is True


def test_noise_columns_follow_the_model_order_and_stop_at_breaks():
    k = np.array([0, 1, 2, 10, 11])  # a record break between samples 2 and 10
    e, f = np.array([1.0, 2.0, 3.0, 4.0, 5.0]), np.array([[10.0], [20.0], [30.0], [40.0], [50.0]])
    E = estimation.noise_columns(e, k, [1, 2], f)
    np.testing.assert_array_equal(E[:, :2], [[0, 0], [1, 0], [2, 1], [0, 0], [4, 0]])  # e_{k-1}, e_{k-2}
    np.testing.assert_array_equal(E[:, 2:], E[:, :2] * f)  # then u e, lag by lag


def small_model(noise_lags=()) -> PolyNarx:
    m = PolyNarx((0, 1), (1, 2), [[], [2], [3], [0], [1, 2], [0, 0]], 1.0, 0.5, noise_lags)
    with torch.no_grad():
        m.theta.copy_(torch.tensor([0.01, 0.6, -0.25, 0.3, 0.2, -0.05], dtype=torch.float64))
        if noise_lags:
            m.noise.copy_(torch.tensor([0.5], dtype=torch.float64))
    return m


def test_free_run_feeds_back_its_own_predictions():
    """`free_run` against the module's torch forward pass fed back step by step."""
    m, rng = small_model(), np.random.default_rng(2)
    u = rng.uniform(-1, 1, 200)
    y0 = np.array([0.1, -0.2])
    got = m.free_run(u, y0)
    y = list(y0)
    for k in range(2, 200):
        x = torch.tensor([m.S_u * u[k], m.S_u * u[k - 1], m.S_y * y[k - 1], m.S_y * y[k - 2]])
        y.append(float(m(x).detach()))
    np.testing.assert_allclose(got, y, rtol=1e-12, atol=1e-12)


def loop_free_run(theta, index, u, y_init, u_lags, y_lags, S_u, S_y, limit):
    """Eq. (30) for one model and one input, one step at a time: the reference of `free_runs`."""
    m, y = len(y_init), np.r_[y_init, np.zeros(len(u) - len(y_init))]
    for k in range(m, len(u)):
        x = np.array([S_u * u[k - i] for i in u_lags] + [S_y * y[k - j] for j in y_lags])
        y[k] = np.clip((features(x[None], index)[0] * theta).sum() / S_y, -limit, limit)
    return y[m:]


def test_free_runs_give_each_run_the_numbers_of_its_own_loop():
    """Runs of different models, inputs, initial outputs and saturations in one loop: each run equal to the last
    bit to its own step-by-step simulation, diverging (saturated, or inf / nan without a bound) ones included."""
    rng = np.random.default_rng(5)
    u_lags, y_lags = (0, 1, 3), (1, 2, 4)
    terms = [[], *([i] for i in range(6)), *(sorted(rng.choice(6, 2).tolist()) for _ in range(14))]
    index = term_index(terms, 6)
    R, n = 7, 300
    thetas = rng.normal(0.0, 0.1, (R, len(terms)))
    thetas[:, 4] += 0.6  # y(k-1)
    thetas[-2:, 4] += 1.0  # two diverging runs
    U, Y0 = rng.uniform(-1.0, 1.0, (R, n)), rng.normal(0.0, 1.0, (R, 4))
    limits = np.r_[np.full(R - 1, 50.0), np.inf]
    with np.errstate(all="ignore"):
        got = free_runs(thetas, index, U, Y0, u_lags, y_lags, 1.0, 1 / 24, limits)
        want = np.stack([loop_free_run(thetas[r], index, U[r], Y0[r], u_lags, y_lags, 1.0, 1 / 24, limits[r])
                         for r in range(R)])  # fmt: skip
    assert np.array_equal(got, want, equal_nan=True)
    assert np.abs(got[-2]).max() == 50.0 and not np.isfinite(got[-1]).all()  # the diverging runs diverged
    both = free_run_poly(thetas[:2], index, U[0], Y0[0], u_lags, y_lags, 1.0, 1 / 24)
    assert np.array_equal(both[1], loop_free_run(thetas[1], index, U[0], Y0[0], u_lags, y_lags, 1.0, 1 / 24, 1e3 * (
        np.abs(Y0[0]).max() + 1.0)))  # fmt: skip


def test_one_step_with_noise_terms_is_the_residual_recursion():
    m, rng = small_model(noise_lags=(1,)), np.random.default_rng(3)
    X, y = rng.uniform(-1, 1, (50, 4)), rng.uniform(-1, 1, 50)
    f = m(torch.as_tensor(X)).detach().numpy()
    want, e_prev = [], 0.0
    for k in range(50):  # yhat_k = f_k + c e_{k-1} / S_y, e_k = S_y (y_k - yhat_k)
        yh = f[k] + 0.5 * e_prev / m.S_y
        want.append(yh)
        e_prev = m.S_y * (y[k] - yh)
    np.testing.assert_allclose(one_step(m, X, y), want, rtol=1e-12)


def test_one_step_with_input_noise_terms_is_the_residual_recursion():
    """yhat_k = f_k + (c_1 + c_01 x_{k,0}) e_{k-1} / S_y with the scaled input x_{k,0}; and the structure
    that rebuilds the model keeps `noise_u_lags`."""
    m = PolyNarx((0, 1), (1, 2), [[], [2], [3], [0]], 1.0, 0.5, noise_lags=(1,), noise_u_lags=(0,))
    with torch.no_grad():
        m.theta.copy_(torch.tensor([0.01, 0.6, -0.25, 0.3], dtype=torch.float64))
        m.noise.copy_(torch.tensor([0.5, 0.3], dtype=torch.float64))
    rng = np.random.default_rng(6)
    X, y = rng.uniform(-1, 1, (50, 4)), rng.uniform(-1, 1, 50)
    f = m(torch.as_tensor(X)).detach().numpy()
    want, e_prev = [], 0.0
    for k in range(50):
        yh = f[k] + (0.5 + 0.3 * X[k, 0]) * e_prev / m.S_y
        want.append(yh)
        e_prev = m.S_y * (y[k] - yh)
    np.testing.assert_allclose(one_step(m, X, y), want, rtol=1e-12)
    assert from_structure(m.structure()).structure() == m.structure()
    with pytest.raises(ValueError, match="noise_u_lags must be distinct lags of u_lags"):
        PolyNarx((0,), (1,), [[0]], noise_lags=(1,), noise_u_lags=(2,))


def test_closed_form_jacobians_match_autograd():
    m, rng = small_model(), np.random.default_rng(4)
    J = PolyJacobian(m)
    for _ in range(5):
        x = rng.uniform(-1, 1, 4)
        xt = torch.tensor(x, requires_grad=True)
        out = m(xt)
        gx_ref, gth_ref = torch.autograd.grad(out, [xt, m.theta])
        y, gx, gth = J.grads(x)
        assert y == pytest.approx(float(out.detach()), rel=1e-12)
        np.testing.assert_allclose(gx, gx_ref.numpy(), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(gth, gth_ref.numpy(), rtol=1e-12, atol=1e-14)
        v, g = J.value_and_gain(x, 0)
        assert v == pytest.approx(y, rel=1e-12) and g == pytest.approx(gx[0], rel=1e-12)


def test_checkpoint_rebuilds_the_model_from_its_structure(tmp_path):
    m = small_model(noise_lags=(1,))
    path = checkpoint.save(tmp_path / "plant_model.pt", "plant_model", m, m.structure(), {}, "h")
    ck = checkpoint.load(path, "plant_model")
    back = checkpoint.restore(kinds.rebuild(ck), ck)
    assert back.structure() == m.structure()
    x = torch.rand(7, 4, dtype=torch.float64)
    torch.testing.assert_close(back(x), m(x))
    assert float(back.noise[0]) == 0.5


@pytest.mark.skipif(export_c.compiler() is None, reason="no C compiler (gcc or cc) on PATH")
def test_c_step_of_a_polynomial_model_matches_python(tmp_path):
    """The exported C step with a polynomial plant model, lock-step with Python to 1e-9 (model and
    controller adapting)."""
    Ts = 1e-4
    plant = BuckConverter(Ts, uncertainty=False, delay=False)
    rng = np.random.default_rng(5)
    u = np.repeat(rng.uniform(-0.4, 0.5, 100), 20)
    y = np.array([plant.reset()] + [plant.step(v) for v in u[1:]])
    S_y = 1 / 24
    model, _, _ = select_scaled(u, y, S_y)
    torch.manual_seed(0)
    ctrl = FuzzyController(2, 3, 3, 5, 1.0, S_y, (-1.0, 1.0))
    settings = {"adapt_model": True, "adapt_controller": True}

    def make():
        return AdaptivePredictive(Ts, model, ctrl, Case3Settings(**settings), (-1.0, 1.0), 0.01, 10.0)

    assert lockstep(make(), export_c.CStep(make(), "double", build_dir=tmp_path), 500) < 1e-9


def select_scaled(u, y, S_y):
    cfg = PolyCfg(degree=2, max_u_lag=1, max_y_lag=2, max_terms=8)
    lags = data.Lags((0, 1), (1, 2))
    X, Y, k = data.regressors(u, y, lags, 1.0, S_y)
    return structure.select(X, Y, k, split_parts(len(k), [0.6, 0.2, 0.2]), u, y, lags, cfg, 1.0, S_y)


def test_candidate_count_without_building_them():
    for n_in, degree in ((1, 1), (4, 2), (12, 2), (7, 3)):
        assert structure.n_candidates(n_in, degree) == len(structure.candidates(n_in, degree))


def test_noise_columns_stop_at_record_breaks():
    k = np.array([3, 4, 5, 9, 10, 11])  # two records: samples 3-5 and 9-11
    e = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_array_equal(estimation.noise_columns(e, k, [1, 2]),
                                  [[0, 0], [1, 0], [2, 1], [0, 0], [4, 0], [5, 4]])  # fmt: skip


def max_zero_by_autograd(model: PolyNarx, X: np.ndarray) -> np.ndarray:
    """The largest |zero| of `sum_i (d yhat / d u_{k-i}) z^-i` per row: torch autograd, then `np.roots`."""
    Xt = torch.as_tensor(X, dtype=torch.float64).requires_grad_(True)
    (J,) = torch.autograd.grad(model(Xt).sum(), Xt)
    n_u = len(model.u_lags)
    return np.array([np.abs(np.roots(b)).max() for b in J[:, :n_u].numpy()])


def test_input_zeros_against_autograd_and_roots():
    """`input_polynomial` = autograd's `d yhat / d u_{k-i}`; `zeros_within` = every root of it inside the
    radius, row by row, for radii on both sides of the roots."""
    rng = np.random.default_rng(5)
    n_in, n_u = 5, 3  # u lags 0..2, y lags 1..2
    cands = structure.candidates(n_in, 2)
    cols = [0, 1, 2, 3, 4, 6, 9, 13, 17, 19]
    m = PolyNarx((0, 1, 2), (1, 2), [list(cands[j]) for j in cols], 1.0, 1.0)
    theta = rng.uniform(-1, 1, len(cols))
    with torch.no_grad():
        m.theta.copy_(torch.as_tensor(theta))
    X = rng.uniform(-1, 1, (200, n_in))
    P = features(X, term_index(cands, n_in))
    B = zeros.input_polynomial(P, zeros.gradient_map(cands, n_u), cols, theta, n_u)
    Xt = torch.as_tensor(X).requires_grad_(True)
    (J,) = torch.autograd.grad(m(Xt).sum(), Xt)
    np.testing.assert_allclose(B, J[:, :n_u].numpy(), rtol=1e-12, atol=1e-12)
    radius = max_zero_by_autograd(m, X)
    for rho in (0.3, 0.7, 1.0, 2.0):
        np.testing.assert_array_equal(zeros.zeros_within(B, rho), radius < rho)
    np.testing.assert_allclose(zeros.zero_radius(B), radius, rtol=1e-9)
    assert 0 < (radius < 1.0).mean() < 1  # both outcomes occur


def test_zero_radius_of_degenerate_input_polynomials():
    """`b = b_0` alone has no zero; `b_0 = 0` has one at infinity (no inverse); `b = 1 - 0.5 z^-1`: 0.5."""
    B = np.array([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, -0.5, 0.0], [1.0, 0.0, -0.25]])
    np.testing.assert_allclose(zeros.zero_radius(B), [0.0, np.inf, 0.5, 0.5])
    np.testing.assert_allclose(zeros.zero_radius(B[:1, :1]), [0.0])


def test_selection_keeps_the_inverse_stable():
    """A non-minimum-phase system (zero at 1.25): unconstrained, FROLS takes `u(k-1)` and the model's zero
    is about 1.25; with `max_zero` = 0.9 every training row's zeros stay within it."""
    rng = np.random.default_rng(6)
    u = rng.uniform(-1, 1, 4000)
    y = np.zeros_like(u)
    for k in range(1, len(u)):
        y[k] = 0.6 * y[k - 1] + 0.8 * u[k] - 1.0 * u[k - 1] + 0.2 * u[k] * u[k] + 1e-3 * rng.standard_normal()
    free = PolyCfg(max_u_lag=2, max_y_lag=2, max_terms=8, noise_lags=[], max_zero=None)
    lags = data.Lags((0, 1, 2), (1, 2))
    X, _, _ = data.regressors(u, y, lags, 1.0, 1.0)
    model, report, cols = select(u, y, free)
    assert "u(k-1)" in report["terms"]
    train = split_parts(len(X), [0.6, 0.2, 0.2])["train"]
    radius = max_zero_by_autograd(model, X[:, cols])
    assert np.median(radius) == pytest.approx(1.25, abs=0.02)
    assert report["input_zero_max"] == pytest.approx(radius[train].max(), rel=1e-9)
    model, report, cols = select(u, y, dataclasses.replace(free, max_zero=0.9))
    radius = max_zero_by_autograd(model, X[:, cols])
    assert model.u_lags == (0, 1) and radius.max() < 0.9
    assert report["input_zero_max"] == pytest.approx(radius[train].max(), rel=1e-9) and report["max_zero"] == 0.9


def test_in_column_gives_the_prediction_as_a_polynomial_in_that_column():
    """`PolyNarx.in_column` and `polyval`: the model with one column replaced, without re-evaluating the terms."""
    from narmax_ctrl.models.polynomial import polyval

    model = PolyNarx((0, 1, 3), (1, 2), [[], [0], [0, 0], [0, 3], [1, 2], [3], [0, 0, 4], [1, 1]], S_u=1.0,
                     S_y=1 / 24)  # fmt: skip
    with torch.no_grad():
        model.theta.copy_(torch.tensor(np.random.default_rng(0).normal(size=len(model.terms))))
    X = torch.tensor(np.random.default_rng(1).normal(size=(40, 5)))
    for col in (0, 1, 4):
        a = model.in_column(X, col)
        assert a.shape == (40, model.degree + 1)
        for v in (torch.tensor(np.random.default_rng(2).normal(size=40)), torch.zeros(40, dtype=torch.float64)):
            Xv = X.clone()
            Xv[:, col] = v
            np.testing.assert_allclose(polyval(a, v).detach().numpy(), model(Xv).detach().numpy(), rtol=1e-12,
                                       atol=1e-12)  # fmt: skip
