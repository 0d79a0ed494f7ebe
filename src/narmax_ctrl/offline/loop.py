"""The frozen Case 3 loop linearised on the plant model: how well damped the offline controller will run.

Frozen, Case 3 applies `u_k = C_F(r_k, ..., r_{k-p}, u_{k-1}, ..., u_{k-q}) + u_X` (31), `u_X` the
PI correction on `e_{k-1} = r_{k-1} - y_{k-1}` (`Kp_X e_{k-1}` plus the integral, `Ki_X Ts e_{k-1}`
added each period). With the reference held, the loop is the controller's recursion on the applied
inputs, the correction and the plant. Linearised on the model at one operating point (the model's
`b_i = d yhat_k / d u_{k-i}`, `a_j = d yhat_k / d y_{k-j}`, the controller's `d_i = d u_k / d u_{k-i}`),
its state `[y_{k-1}, ..., u_{k-1}, ..., integral]` advances by a matrix whose eigenvalues are the
loop's modes. The structure check (`evaluation.inverse_structure`) takes the medians of an inverse's
structure; a controller can pass it and still leave an oscillatory mode near the unit circle over
part of the operating range, which the plant's echo, delay and drift then push over the edge (the
seed 0 stage in 0.05 V noise: docs/identification.md, "Why output error on a noisy plant needs the
controller's loop check").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..online.settings import Case3Settings

#: modes at a larger |angle| [rad per sample] count as oscillatory (the integral's slow mode is real)
OSCILLATORY = 0.3
#: the percentile of the rows' radii the check takes (a few rows at the edge of the range may exceed it)
PERCENTILE = 99.0


def correction_gains() -> dict[str, float]:
    """The PI correction's gains the check takes: Case 3's defaults (`Case3Settings.Kp_X`, `Ki_X`), not a run's
    `case.*` (the offline stage is shared by every Case 3 run of its configuration)."""
    c3 = Case3Settings()
    return {"Kp_X": c3.Kp_X, "Ki_X": c3.Ki_X}


def loop_matrices(b: dict[int, np.ndarray], a: dict[int, np.ndarray], d: dict[int, np.ndarray], kp: float,
                  ki_ts: float) -> np.ndarray:  # fmt: skip
    """`(rows, n, n)` state matrices of the frozen loop, per row: `b[i]`, `a[j]` the model's derivatives by
    `u_{k-i}` (`i >= 0`), `y_{k-j}` (`j >= 1`); `d[i]` the controller's by `u_{k-i}` (`i >= 1`); `kp`, `ki_ts`
    the correction's gains (`Ki_X Ts`). The state is `[y_{k-1..}, u_{k-1..}, integral]`."""
    rows = len(next(iter(b.values())))
    ny, nu = max(a), max(max(b), max(d), 1)
    n = ny + nu + 1
    cu = np.zeros((rows, n))  # u_k = sum_i d_i u_{k-i} - (Kp + Ki Ts) y_{k-1} + integral
    for i, v in d.items():
        cu[:, ny + i - 1] += v
    cu[:, 0] -= kp + ki_ts
    cu[:, n - 1] = 1.0
    cy = b.get(0, np.zeros(rows))[:, None] * cu  # y_k = b_0 u_k + sum_i b_i u_{k-i} + sum_j a_j y_{k-j}
    for j, v in a.items():
        cy[:, j - 1] += v
    for i, v in b.items():
        if i > 0:
            cy[:, ny + i - 1] += v
    A = np.zeros((rows, n, n))
    A[:, 0], A[:, ny] = cy, cu
    A[:, np.arange(1, ny), np.arange(ny - 1)] = 1.0  # the past outputs shift
    A[:, np.arange(ny + 1, ny + nu), np.arange(ny, ny + nu - 1)] = 1.0  # the past inputs shift
    A[:, n - 1, 0], A[:, n - 1, n - 1] = -ki_ts, 1.0  # the integral adds Ki Ts e_{k-1} = -Ki Ts y_{k-1}
    return A


def oscillatory_radius(A: np.ndarray) -> np.ndarray:
    """Per matrix, the largest |eigenvalue| among those off the real axis by more than `OSCILLATORY`."""
    ev = np.linalg.eigvals(A)
    return np.where(np.abs(np.angle(ev)) > OSCILLATORY, np.abs(ev), 0.0).max(-1)


@dataclass(frozen=True)
class LoopCheck:
    """The check's data: the model's regressors `X` and the controller's data vectors `D` at the same test
    rows; the plant's period; the largest radius accepted."""

    X: torch.Tensor
    D: torch.Tensor
    Ts: float
    max_radius: float

    def radius(self, ctrl: torch.nn.Module, model: torch.nn.Module) -> float:
        """The `PERCENTILE`-th percentile over the rows of the oscillatory modes' radius."""
        return float(np.percentile(oscillatory_radius(self.matrices(ctrl, model)), PERCENTILE))

    def matrices(self, ctrl: torch.nn.Module, model: torch.nn.Module) -> np.ndarray:
        """The loop's state matrix at each row (`loop_matrices`), at Case 3's default correction gains
        (`Case3Settings.Kp_X`, `Ki_X`); the derivatives by autograd."""
        X = self.X.detach().clone().requires_grad_(True)
        D = self.D.detach().clone().requires_grad_(True)
        (gx,) = torch.autograd.grad(model(X).sum(), X)
        (gd,) = torch.autograd.grad(ctrl(D).sum(), D)
        gx, gd, nu = gx.double().numpy(), gd.double().numpy(), len(model.u_lags)
        b = {i: gx[:, c] * model.S_u for c, i in enumerate(model.u_lags)}
        a = {j: gx[:, nu + c] * model.S_y for c, j in enumerate(model.y_lags)}
        d = {i: gd[:, ctrl.p + i] * ctrl.S_u for i in range(1, ctrl.q + 1)}
        gains = correction_gains()
        return loop_matrices(b, a, d, gains["Kp_X"], gains["Ki_X"] * self.Ts)
