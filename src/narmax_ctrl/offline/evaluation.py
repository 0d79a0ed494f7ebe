"""How good the offline stage is: the model's one-step and free-run errors, the ARX baseline, the inverse."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from .. import models
from ..echo import Echo
from ..models import FuzzyController, PlantModel
from ..models.narx import simulate_parallel
from .loop import LoopCheck


def segments(k: np.ndarray, m: int) -> list[tuple[int, int]]:
    """The contiguous runs of the sample indices `k` as `(first sample, end)` windows with `m` leading
    samples: a free run restarts from measured outputs where `k` jumps (a break between two records)."""
    return [(int(k[r[0]]) - m, int(k[r[-1]]) + 1) for r in runs(k) if r.size]


def runs(k: np.ndarray) -> list[np.ndarray]:
    """The positions in `k` of each contiguous run of sample indices (a new run where `k` jumps)."""
    return np.split(np.arange(len(k)), np.flatnonzero(np.diff(k) != 1) + 1)


def free_run_rows(model: Any, u: np.ndarray, y: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Parallel simulation (30) over the rows `k`, one run per contiguous segment; aligned with `y[k]`."""
    m = max(*model.u_lags, *model.y_lags)
    return np.concatenate([model.free_run(u[a:b], y[a : a + m])[m:] for a, b in segments(k, m)])


def one_step_rows(model: PlantModel, X: np.ndarray, y: np.ndarray, k: np.ndarray) -> np.ndarray:
    """One-step predictions (28) over the rows `k` (`X` their regressors), one run per contiguous
    segment (a noise model's residuals restart at a break); aligned with `y[k]`."""
    return np.concatenate([models.one_step(model, X[r], y[k[r]]) for r in runs(k)])


def model_metrics(model: PlantModel, u: np.ndarray, y: np.ndarray, k_test: np.ndarray, X_test: torch.Tensor,
                  predict=None) -> dict[str, Any]:  # fmt: skip
    """One-step and free-run errors on the test part. NRMSE = RMSE / std(y_test)."""
    X = X_test.double().numpy()
    one = one_step_rows(model, X, y, k_test) if predict is None else predict(X)
    return error_metrics(one, free_run_rows(model, u, y, k_test), y[k_test])


def test_metrics(model: Any, d: Any, predict=None) -> dict[str, Any]:
    """`model_metrics` on the test part of `d` (`IdentificationData`); on the measured output, the echo
    added back, where the model describes the undelayed one (`model.echo`)."""
    test = d.k[d.parts["test"]]
    m = model_metrics(model, d.u, d.y, test, d.Xs["test"], predict)
    if d.echo is None:
        return m
    return echoed_metrics(m, d.echo, d.measured(), d.t, test) | {"echo": d.echo.as_dict()}


def echoed_metrics(mm: dict[str, Any], echo: Echo, y: np.ndarray, t: np.ndarray, k_test: np.ndarray) -> dict[str, Any]:
    """`model_metrics` of a core fitted to the undelayed output, on the output `y` (at times `t`): its
    predictions with the echo added, from the measured outputs (one-step) or its own (free run)."""
    one = echo.outputs(mm["_one_step"], y, t, k_test, free=False)
    return error_metrics(one, echo.outputs(mm["_free_run"], y, t, k_test, free=True), y[k_test])


def error_metrics(one: np.ndarray, free: np.ndarray, y_test: np.ndarray) -> dict[str, Any]:
    """One-step and free-run errors of predictions against `y_test`. NRMSE = RMSE / std(y_test)."""
    sd = float(np.std(y_test))
    e1, ef = one - y_test, free - y_test
    return {
        "one_step_rmse": float(np.sqrt(np.mean(e1**2))),
        "one_step_nrmse": float(np.sqrt(np.mean(e1**2)) / sd),
        "free_run_rmse": float(np.sqrt(np.mean(ef**2))),
        "free_run_nrmse": float(np.sqrt(np.mean(ef**2)) / sd),
        "sum_abs_emod_test": float(np.sum(np.abs(ef))),
        "sum_abs_emod_one_step_test": float(np.sum(np.abs(e1))),
        "max_abs_emod_test": float(np.max(np.abs(ef))),
        "_one_step": one,
        "_free_run": free,
    }


class LinearARX:
    """Least-squares ARX on the same regressors, with a bias: the baseline the network must beat."""

    def __init__(self, X: np.ndarray, Y: np.ndarray, lags: PlantModel) -> None:
        A = np.hstack([X, np.ones((X.shape[0], 1))])
        self.theta = np.linalg.lstsq(A, Y, rcond=None)[0]
        self.u_lags, self.y_lags, self.S_u, self.S_y = lags.u_lags, lags.y_lags, lags.S_u, lags.S_y

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return X @ self.theta[:-1] + self.theta[-1]

    def free_run(self, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
        w, b = self.theta[:-1], float(self.theta[-1])
        return simulate_parallel(lambda x: float(w @ x) + b, u, y_init, self.u_lags, self.y_lags, self.S_u, self.S_y)


def inverse_structure(ctrl: FuzzyController, model: PlantModel, D: torch.Tensor, X: torch.Tensor,
                      loop: LoopCheck | None = None) -> dict[str, Any]:  # fmt: skip
    """Acceptance of a controller on its structure, not its fit.

    `S` = sum of `du_k/du_{k-i}` (a true inverse has `S < 1`; "repeat the last
    u" has `S ~ 1`); `du/dy_k` against `1/b0`, `b0 = d yhat_k / d u_k` of the
    model; medians over the test data. Accepted: `S < 1` and
    `b0 * du/dy_k` in `[0.5, 2]`; with `loop`, also the frozen Case 3 loop's
    oscillatory radius (`offline.loop`) below `loop.max_radius`.
    """
    D = D.detach().clone().requires_grad_(True)
    (gd,) = torch.autograd.grad(ctrl(D).sum(), D)
    X = X.detach().clone().requires_grad_(True)
    (gx,) = torch.autograd.grad(model(X).sum(), X)
    du_dy = gd[:, 0] * ctrl.S_y  # per volt
    S = gd[:, ctrl.p + 1 :].sum(-1) * ctrl.S_u
    b0 = gx[:, model.u_lags.index(0)] * model.S_u if 0 in model.u_lags else torch.full_like(du_dy, math.nan)
    s_med, dy_med, b0_med = float(S.median()), float(du_dy.median()), float(b0.median())
    ratio = dy_med * b0_med
    radius = loop.radius(ctrl, model) if loop is not None else None
    damped = radius is None or radius < loop.max_radius
    return {"sum_past_u_sensitivity": s_med, "du_dy": dy_med, "b0": b0_med, "inverse_gain_ratio": ratio,
            "loop_radius": radius, "accepted": bool(s_med < 1.0 and 0.5 <= ratio <= 2.0 and damped)}  # fmt: skip
