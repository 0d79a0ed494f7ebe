"""The polynomial model's coefficient estimators on given terms: extended least squares (`els`, with the
noise part) and output error (`output_error`, the free-run error), used by `structure` and `crossval`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from .. import data
from ..models.polynomial import free_run_poly
from .evaluation import segments

#: forward-difference step of the output-error Jacobian, relative to |theta| (at least the floor)
FD_STEP, FD_FLOOR = 1e-7, 1e-3


def noise_columns(e: np.ndarray, k: np.ndarray, noise_lags: Sequence[int],
                  factors: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """`(rows, n_noise)` past residuals `e_{k-j}` of each row (`k` ascending), zero where the lag
    crosses a record break (no row holds sample `k - j`); then the same times each column of `factors`
    (`(rows, m)`: the scaled inputs `S_u u_{k-i}` of `noise_u_lags`), in `PolyNarx.noise` order."""
    E = np.zeros((len(k), len(noise_lags)))
    for c, j in enumerate(noise_lags):
        src = np.minimum(np.searchsorted(k, k - j), len(k) - 1)
        ok = k[src] == k - j
        E[ok, c] = e[src[ok]]
    if factors is None or not factors.shape[1]:
        return E
    return np.hstack([E, *(E * factors[:, i : i + 1] for i in range(factors.shape[1]))])


def els(Phi: np.ndarray, Y: np.ndarray, k: np.ndarray, noise_lags: Sequence[int], iterations: int,
        factors: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Extended least squares: the process coefficients `theta` and the noise coefficients `c`, fitted
    together on the residuals of the previous pass (the first pass: plain least squares); and the last
    residuals `e`. `factors` as in `noise_columns`."""
    theta = np.linalg.lstsq(Phi, Y, rcond=None)[0]
    c = np.zeros(0)
    e = Y - Phi @ theta
    for _ in range(iterations if noise_lags else 0):
        E = noise_columns(e, k, noise_lags, factors)
        sol = np.linalg.lstsq(np.hstack([Phi, E]), Y, rcond=None)[0]
        theta, c = sol[: Phi.shape[1]], sol[Phi.shape[1] :]
        e = Y - Phi @ theta - E @ c
    return theta, c, e


def output_error(theta: np.ndarray, index: np.ndarray, u: np.ndarray, y: np.ndarray, k: np.ndarray,
                 lags: data.Lags, S_u: float, S_y: float, max_evaluations: int) -> np.ndarray:  # fmt: skip
    """The coefficients of the terms `index` (over the regressors of `lags`) that minimise the free-run
    error on the rows `k` (one simulation per contiguous run, from its measured first outputs), from
    `theta`: trust-region least squares (scipy's `least_squares`), the Jacobian by forward differences
    with every perturbed model simulated at once. For output (sensor) noise the free-run error of an
    exact model is the noise itself, so this estimate is consistent where equation-error least squares
    is biased by the noise in the lagged outputs."""
    m = lags.max_lag
    runs = segments(k, m)

    def errors(thetas: np.ndarray) -> np.ndarray:
        out = []
        for a, b in runs:
            with np.errstate(all="ignore"):
                out.append(free_run_poly(thetas, index, u[a:b], y[a : a + m], lags.u, lags.y, S_u, S_y) - y[a + m : b])
        return np.concatenate(out, -1)  # a diverging model saturates (free_run_poly's bound): finite

    def jacobian(th: np.ndarray) -> np.ndarray:
        h = FD_STEP * np.maximum(np.abs(th), FD_FLOOR)
        r = errors(np.vstack([th, th + np.diag(h)]))
        return ((r[1:] - r[0]) / h[:, None]).T

    fit = least_squares(lambda th: errors(th[None])[0], np.asarray(theta, dtype=float), jac=jacobian,
                        x_scale="jac", max_nfev=max_evaluations)  # fmt: skip
    return fit.x
