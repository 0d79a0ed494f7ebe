"""The frozen Case 3 loop linearised on the model (`offline.loop`) against its transfer-function poles."""

import numpy as np
import pytest
import torch

from narmax_ctrl.offline.loop import OSCILLATORY, LoopCheck, loop_matrices, oscillatory_radius
from narmax_ctrl.online.settings import Case3Settings


def poles(a: dict[int, float], b: dict[int, float], d: dict[int, float], kp: float, ki_ts: float) -> np.ndarray:
    """Roots in z of (1 - A)(1 - D)(1 - w) + B w (kp (1 - w) + ki_ts), w = 1/z: the model (1 - A) y = B u,
    the controller (1 - D) u = u_X, the correction u_X = -(kp + ki_ts / (1 - w)) w y (reference held)."""
    P = np.polynomial.polynomial

    def series(c: dict[int, float], n: int) -> np.ndarray:
        out = np.zeros(n + 1)
        for i, v in c.items():
            out[i] = v
        return out

    one = np.array([1.0])
    lhs = P.polymul(P.polymul(P.polysub(one, series(a, max(a))), P.polysub(one, series(d, max(d)))), [1.0, -1.0])
    rhs = P.polymul(P.polymul(series(b, max(b)), [0.0, 1.0]), [kp + ki_ts, -kp])
    char_w = P.polyadd(lhs, rhs)  # in ascending powers of w; z^N char_w(1/z) has them reversed
    return np.roots(char_w)  # np.roots takes descending powers: these are the roots in z


@pytest.mark.parametrize("seed", range(4))
def test_the_state_matrix_has_the_transfer_functions_poles(seed):
    rng = np.random.default_rng(seed)
    a = {1: 1.2 + 0.2 * rng.standard_normal(), 2: -0.5 + 0.1 * rng.standard_normal()}
    b = {0: 0.8 + 0.2 * rng.standard_normal(), 1: 0.3 * rng.standard_normal(), 3: 0.2 * rng.standard_normal()}
    d = {i: 0.2 * rng.standard_normal() for i in (1, 2, 3)}
    kp, ki_ts = 0.02 + 0.1 * rng.random(), 0.01 + 0.05 * rng.random()
    A = loop_matrices({i: np.array([v]) for i, v in b.items()}, {j: np.array([v]) for j, v in a.items()},
                      {i: np.array([v]) for i, v in d.items()}, kp, ki_ts)[0]  # fmt: skip
    expected = poles(a, b, d, kp, ki_ts)
    ev = np.linalg.eigvals(A)
    ev = ev[np.abs(ev) > 1e-9]  # the state has more entries than the loop's order: zero modes besides
    assert np.sort_complex(np.round(ev, 8)) == pytest.approx(np.sort_complex(np.round(expected, 8)), abs=1e-6)


def test_only_modes_off_the_real_axis_count_as_oscillatory():
    def mode(r: float, angle: float) -> np.ndarray:
        return r * np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])

    A = np.zeros((3, 3, 3))
    A[0, :2, :2], A[0, 2, 2] = mode(0.9, 1.0), 0.99  # an oscillatory 0.9 beside a real 0.99
    A[1, :2, :2], A[1, 2, 2] = mode(0.95, 0.5 * OSCILLATORY), 0.5  # a slow rotation is not oscillatory
    A[2, :2, :2], A[2, 2, 2] = mode(0.7, 2.0), -0.8  # nor is a real negative mode (angle pi: it is)
    assert oscillatory_radius(A) == pytest.approx([0.9, 0.0, 0.8])


class LinearModel(torch.nn.Module):
    """yhat = sum b_i u_{k-i} + sum a_j y_{k-j} on the scaled regressors `[S_u u.., S_y y..]`."""

    u_lags, y_lags, S_u, S_y = (0, 1, 3), (1, 2), 2.0, 0.5

    def __init__(self, b: list[float], a: list[float]) -> None:
        super().__init__()
        self.w = torch.tensor([*(v / self.S_u for v in b), *(v / self.S_y for v in a)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x @ self.w


class LinearController(torch.nn.Module):
    """u = sum d_i u_{k-i} + c . r on the data vector `[S_y r_k, .., S_y r_{k-p}, S_u u_{k-1}, ..]`."""

    p, q, S_u, S_y = 2, 3, 2.0, 0.5

    def __init__(self, d: list[float]) -> None:
        super().__init__()
        self.w = torch.tensor([0.3, -0.1, 0.05, *(v / self.S_u for v in d)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x @ self.w


def test_the_check_takes_the_derivatives_in_the_plants_units():
    """`LoopCheck.radius` on linear modules with scalers: the poles of the unscaled loop at Case 3's gains."""
    a, b, d, Ts = [1.5, -0.7], [0.6, 0.2, -0.1], [0.3, -0.2, 0.1], 1e-4
    c3 = Case3Settings()
    expected = poles(dict(zip((1, 2), a, strict=True)), dict(zip((0, 1, 3), b, strict=True)),
                     dict(zip((1, 2, 3), d, strict=True)), c3.Kp_X, c3.Ki_X * Ts)  # fmt: skip
    oscillating = expected[np.abs(np.angle(expected)) > OSCILLATORY]
    assert oscillating.size  # the case is a test of the oscillatory radius
    rows = 5
    check = LoopCheck(torch.randn(rows, 5), torch.randn(rows, 6), Ts, 0.97)
    assert check.radius(LinearController(d), LinearModel(b, a)) == pytest.approx(np.abs(oscillating).max())
