"""Closed-form forward passes and derivatives of the offline models on float64 NumPy arrays.

The online loop cannot afford eager autograd per step (DESIGN section 7);
these compute, for one input vector, the output, its derivative with respect
to the input, and with respect to the flat parameter vector `theta`, whose
layout is that of the `nn.Module`'s `parameters()` (so a `theta` maps back onto
the module with `vector_to_parameters`). The arithmetic is in compiled
kernels (`kernels.py`); `theta` is a NumPy vector the online updates change in
place (the named blocks are views into it). Checked against `torch.autograd`
in the tests.
"""

from __future__ import annotations

import numpy as np
import torch

from ..models import FuzzyController, NarxPlant, PolyNarx
from . import kernels


def _flat(module: torch.nn.Module) -> np.ndarray:
    return torch.nn.utils.parameters_to_vector(module.parameters()).detach().double().numpy().copy()


class NarxJacobian:
    """`NarxPlant` (tanh hidden layer): `yhat = (w2 . tanh(W1 x + b1) + b2) / S_y`."""

    def __init__(self, model: NarxPlant) -> None:
        if model.activation != "tanh":
            raise ValueError("the online stage's closed-form Jacobians support the tanh hidden layer only")
        self.h, self.n = model.hidden.out_features, model.hidden.in_features
        self.S_u, self.S_y = model.S_u, model.S_y
        self.u_lags, self.y_lags = model.u_lags, model.y_lags
        self.theta = _flat(model)
        h, n, t = self.h, self.n, self.theta
        self.W1 = t[: h * n].reshape(h, n)
        self.b1 = t[h * n : h * n + h]
        self.w2 = t[h * n + h : h * n + 2 * h]
        self.b2 = t[h * n + 2 * h :]
        self._hd = np.zeros(h)

    def __call__(self, x: np.ndarray) -> float:
        return kernels.narx_forward(self.W1, self.b1, self.w2, self.b2[0], self.S_y, x, self._hd)

    def grads(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """`(yhat, d yhat/dx, d yhat/d theta)`."""
        gx, gth = np.empty(self.n), np.empty(self.theta.size)
        y = kernels.narx_grads(self.W1, self.b1, self.w2, self.b2[0], self.S_y, x, self._hd, gx, gth)
        return y, gx, gth

    def value_and_gain(self, x: np.ndarray, col: int) -> tuple[float, float]:
        """`(yhat, d yhat / d x[col])` from one pass."""
        return kernels.narx_value_gain(self.W1, self.b1, self.w2, self.b2[0], self.S_y, x, col, self._hd)


class PolyJacobian:
    """`PolyNarx`'s process part: `yhat = sum_t theta_t phi_t(x) / S_y` (the noise part needs past
    residuals; the online loop predicts from the process part, as a free run does)."""

    def __init__(self, model: PolyNarx) -> None:
        self.n = len(model.u_lags) + len(model.y_lags)
        self.S_u, self.S_y = model.S_u, model.S_y
        self.u_lags, self.y_lags = model.u_lags, model.y_lags
        self.index = np.ascontiguousarray(model.index, dtype=np.int64)
        self.theta = _flat(model)

    def __call__(self, x: np.ndarray) -> float:
        return kernels.poly_forward(self.index, self.theta, self.S_y, x)

    def grads(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """`(yhat, d yhat/dx, d yhat/d theta)`."""
        gx, gth = np.empty(self.n), np.empty(self.theta.size)
        y = kernels.poly_grads(self.index, self.theta, self.S_y, x, gx, gth)
        return y, gx, gth

    def value_and_gain(self, x: np.ndarray, col: int) -> tuple[float, float]:
        """`(yhat, d yhat / d x[col])` from one pass."""
        return kernels.poly_value_gain(self.index, self.theta, self.S_y, x, col)


class FuzzyJacobian:
    """`FuzzyController`: softmax rule weights of Gaussian distances, singleton consequents (eq. 6a)."""

    def __init__(self, ctrl: FuzzyController) -> None:
        self.n, self.M, self.dim = ctrl.n, ctrl.M, ctrl.dim
        self.p, self.q = ctrl.p, ctrl.q
        self.S_u, self.S_y = ctrl.S_u, ctrl.S_y
        self.floor = ctrl.width_floor
        self.u_bounds = ctrl.u_bounds
        self.theta = _flat(ctrl)
        n, M, dim, t = self.n, self.M, self.dim, self.theta
        self.C = t[: n * dim].reshape(n, dim)
        self.centers = t[n * dim : n * dim + n * M].reshape(n, M)
        self.width_raw = t[n * dim + n * M : n * dim + 2 * n * M].reshape(n, M)
        self.h = t[n * dim + 2 * n * M :]
        self.inv_sig, self.sigmoid = np.empty((n, M)), np.empty((n, M))
        self._z, self._diff, self._phi, self._dz = np.empty(n), np.empty((n, M)), np.empty(M), np.empty(n)
        self.refresh()

    def refresh(self) -> None:
        """Recompute what depends on the widths only; call after every change of `theta`."""
        kernels.fuzzy_refresh(self.width_raw, self.floor, self.inv_sig, self.sigmoid)

    def project(self) -> None:
        """Consequents inside `[u_L, u_U]` (so is `u`, a convex combination of them); refreshes the caches."""
        np.clip(self.h, self.u_bounds[0] * self.S_u, self.u_bounds[1] * self.S_u, out=self.h)
        self.refresh()

    def __call__(self, d: np.ndarray) -> float:
        return kernels.fuzzy_value(
            self.C, self.centers, self.inv_sig, self.h, self.S_u, d, self._z, self._diff, self._phi
        )

    def grads(self, d: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """`(u, du/dd, du/dtheta)`."""
        gd, gth = np.empty(self.dim), np.empty(self.theta.size)
        u = kernels.fuzzy_grads(
            self.C, self.centers, self.inv_sig, self.sigmoid, self.h, self.S_u, d, self._z, self._diff, self._phi,
            self._dz, gd, gth,
        )  # fmt: skip
        return u, gd, gth
