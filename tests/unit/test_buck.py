"""BuckConverter against closed forms, an independent exact simulator, and its own eigenvalues."""

import numpy as np
import pytest
from plant_reference import reference_output, rich_input
from scipy.linalg import expm

from narmax_ctrl.plants import BuckConverter, BuckParams
from narmax_ctrl.plants.expm2 import expm2

# DC outputs at R = 6 from an independent simulation (DESIGN section 2)
CHECK_U = [-0.5, 0.0, 0.3, 0.5, 1.0]
CHECK_VO = {False: [-16.467, -0.813, 8.248, 14.157, 28.488], True: [-18.297, -0.904, 9.164, 15.730, 31.653]}


def closed_form_dc(u: float, zeta: float) -> float:
    p = BuckParams()
    v_c = p.R_nom * ((p.V_in + p.V_D) * u - p.V_D) / (p.R_nom + p.R_L + p.R_M * u)
    return v_c / (1 - zeta)


@pytest.mark.parametrize("delay", [False, True])
@pytest.mark.parametrize("i", range(len(CHECK_U)))
def test_dc_steady_state(delay, i):
    u = CHECK_U[i]
    plant = BuckConverter(1e-4, uncertainty=False, delay=delay)
    y = plant.simulate(np.full(4000, u)).y  # 0.4 s: far past the 12 ms settling
    expected = closed_form_dc(u, 0.1 if delay else 0.0)
    assert y[-1] == pytest.approx(expected, abs=1e-6)
    assert y[-1] == pytest.approx(CHECK_VO[delay][i], abs=1e-3)


@pytest.mark.parametrize("delay", [False, True])
def test_steady_input_inverts_steady_output(delay):
    plant = BuckConverter(delay=delay)
    u = np.linspace(-0.5, 1.0, 13)
    assert plant.steady_input(plant.steady_output(u)) == pytest.approx(u, abs=1e-12)


def test_output_sampled_after_the_hold():
    """t[k] = (k+1) Ts and y[0] already responds to u[0]."""
    plant = BuckConverter(1e-4)
    res = plant.simulate(np.full(5, 0.5))
    assert res.t == pytest.approx(1e-4 * np.arange(1, 6))
    assert plant.reset() == 0.0
    assert abs(res.y[0]) > 0.1


@pytest.mark.parametrize(
    "m",
    [
        [[-0.2, -0.9], [0.8, -0.1]],  # complex eigenvalues (the LC ringing)
        [[-2.0, 0.3], [0.1, -0.5]],  # real, distinct
        [[-1.0, 1.0], [0.0, -1.0]],  # repeated (q = 0)
        [[0.0, 0.0], [0.0, 0.0]],
    ],
)
def test_expm2_matches_scipy(m):
    assert np.array(expm2(*np.ravel(m))).reshape(2, 2) == pytest.approx(expm(np.array(m)), rel=1e-13, abs=1e-15)


def test_nominal_model_matches_exact_reference():
    """(1a): the ZOH step is exact, so only rounding separates it from the reference."""
    Ts = 1e-4
    u = rich_input(10_000, Ts)
    ref, x_ref = reference_output(u, Ts, uncertainty=False, delay=False)
    res = BuckConverter(Ts, uncertainty=False, delay=False).simulate(u)
    assert np.max(np.abs(res.y - ref)) < 1e-9
    assert np.max(np.abs(res.x - x_ref)) < 1e-9


def test_full_model_delayed_output_accuracy():
    """(1b) over 1 s of a rich input: the interpolated history costs microvolts (target 1e-3 V)."""
    Ts = 1e-4
    u = rich_input(10_000, Ts)
    ref, _ = reference_output(u, Ts)
    res = BuckConverter(Ts).simulate(u)
    err = np.max(np.abs(res.y - ref))
    assert err < 1e-4, err  # measured 2.4e-6 V


def test_accuracy_does_not_depend_on_controller_period():
    """The same input signal held at 1e-4 gives the same output whether the plant steps at 1e-4 or 2e-5."""
    u = rich_input(3000, 1e-4)
    coarse = BuckConverter(1e-4).simulate(u)
    fine = BuckConverter(2e-5).simulate(np.repeat(u, 5))
    assert np.max(np.abs(fine.y[4::5] - coarse.y)) < 1e-5


@pytest.mark.parametrize("uncertainty,delay,tol", [(False, False, 1e-10), (True, True, 3e-5)])
def test_integrators_agree_short(uncertainty, delay, tol):
    """zoh vs solve_ivp (continuous R(t)) over 300 steps; full model differs by the frozen R (microvolts)."""
    Ts = 1e-4
    u = rich_input(300, Ts)
    a = BuckConverter(Ts, uncertainty=uncertainty, delay=delay).simulate(u)
    b = BuckConverter(Ts, uncertainty=uncertainty, delay=delay, integrator="solve_ivp").simulate(u)
    assert np.max(np.abs(a.y - b.y)) < tol


@pytest.mark.slow
def test_integrators_agree_one_second():
    """Full model, 1 s: freezing R at mid-interval costs a few microvolts, not more."""
    Ts = 1e-4
    u = rich_input(10_000, Ts)
    a = BuckConverter(Ts).simulate(u)
    b = BuckConverter(Ts, integrator="solve_ivp").simulate(u)
    assert np.max(np.abs(a.y - b.y)) < 3e-5


def _peaks(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local maxima refined by a parabola through three samples."""
    i = np.nonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]))[0] + 1
    a, b, c = y[i - 1], y[i], y[i + 1]
    d = 0.5 * (a - c) / (a - 2 * b + c)
    dt = t[1] - t[0]
    return t[i] + d * dt, b - 0.25 * (a - c) * d


def test_step_ringing_matches_linearised_eigenvalues():
    """Nominal step u = 0.5: peak spacing 2 pi / omega_d and decay exp(sigma T_d) from eig(A(R, u))."""
    plant = BuckConverter(1e-6, uncertainty=False, delay=False)
    u0 = 0.5
    res = plant.simulate(np.full(5000, u0))
    tp, yp = _peaks(res.t, res.y - plant.steady_output(u0))
    lam = np.linalg.eigvals(plant.system(plant.p.R_nom, u0)[0])
    sigma, omega = lam.real[0], abs(lam.imag[0])
    assert np.diff(tp) == pytest.approx(2 * np.pi / omega, rel=2e-3)
    assert yp[1:] / yp[:-1] == pytest.approx(np.exp(sigma * 2 * np.pi / omega), rel=1e-2)
    # and the check values: about -2816 +/- 6591j rad/s at u = 1 and -1447 +/- 6861j at u = 0
    assert np.linalg.eigvals(plant.system(6.0, 1.0)[0]) == pytest.approx([-2816 + 6591j, -2816 - 6591j], rel=1e-3)
    assert np.linalg.eigvals(plant.system(6.0, 0.0)[0]) == pytest.approx([-1447 + 6861j, -1447 - 6861j], rel=1e-3)


def test_step_response_check_values():
    """Step u = 0.5 from rest: nominal peak 19.44 V on the 1e-4 grid, 2 % settling 1.6 ms; delayed: 15.73 V, ~12 ms."""
    nominal = BuckConverter(1e-4, uncertainty=False, delay=False).simulate(np.full(300, 0.5))
    assert nominal.y.max() == pytest.approx(19.44, abs=0.01)
    fine = BuckConverter(1e-5, uncertainty=False, delay=False)
    res = fine.simulate(np.full(3000, 0.5))
    outside = np.abs(res.y - fine.steady_output(0.5)) > 0.02 * fine.steady_output(0.5)
    assert res.t[np.nonzero(outside)[0][-1]] == pytest.approx(1.6e-3, abs=0.1e-3)
    delayed = BuckConverter(1e-5, uncertainty=False, delay=True)
    res = delayed.simulate(np.full(5000, 0.5))
    outside = np.abs(res.y - 15.73) > 0.02 * 15.73
    assert res.y[-1] == pytest.approx(15.73, abs=0.01)
    assert res.t[np.nonzero(outside)[0][-1]] == pytest.approx(12e-3, abs=1e-3)


def test_measurement_noise_is_seeded_and_additive():
    u = rich_input(2000, 1e-4)
    clean = BuckConverter().simulate(u).y
    a = BuckConverter(noise_std=0.05, seed=3).simulate(u).y
    b = BuckConverter(noise_std=0.05, seed=3).simulate(u).y
    c = BuckConverter(noise_std=0.05, seed=4).simulate(u).y
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a - clean) == pytest.approx(0.05, rel=0.1)
    assert abs(np.mean(a - clean)) < 0.005


def test_measurement_noise_is_not_the_stream_the_excitation_draws_from():
    """The offline stage draws its excitation from `default_rng(seed)`: the noise of the same seed must
    not be that stream (it was: `noise_k` equalled its `(k+1)`-th normal), whatever the offset."""
    n, seed = 4000, 2
    u = rich_input(n, 1e-4)
    noise = BuckConverter(noise_std=1.0, seed=seed).simulate(u).y - BuckConverter().simulate(u).y
    stream = np.random.default_rng(seed).standard_normal(n + 8)
    for shift in range(8):
        r = np.corrcoef(noise, stream[shift : shift + n])[0, 1]
        assert abs(r) < 4 / np.sqrt(n), shift


def test_uncertainty_changes_the_load():
    plant = BuckConverter()
    assert plant.load(0.75) == pytest.approx(6.0 + 0.52)  # sin(2 pi 0.75 / 3) = 1
    assert BuckConverter(uncertainty=False).load(0.75) == 6.0
    assert plant.tau(-np.pi / 20) == pytest.approx(0.0, abs=1e-15)  # sin(10 t) = -1


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"Ts": 0.0}, "Ts must be > 0"),
        ({"integrator": "rk4"}, "integrator must be one of"),
        ({"L": -1.0}, "L must be > 0"),
        ({"zeta": 1.0}, "zeta must lie in"),
        ({"R_q": 1.0}, "unknown BuckConverter parameter"),
        ({"x0": [1.0]}, r"x0 must be two numbers \[i_L, v_C\]"),
    ],
)
def test_invalid_parameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BuckConverter(**kwargs)
