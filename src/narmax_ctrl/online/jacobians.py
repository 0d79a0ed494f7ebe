"""Closed-form forward passes and derivatives of the offline models on float64 NumPy arrays.

The online loop cannot afford eager autograd per step (DESIGN section 7);
these compute, for one input vector, the output, its derivative with respect
to the input, and with respect to the flat parameter vector `theta`, whose
layout is that of the `nn.Module`'s `parameters()` (so a `theta` maps back onto
the module with `vector_to_parameters`). Checked against `torch.autograd` in
the tests.
"""

from __future__ import annotations

import numpy as np
import torch

from ..models import FuzzyController, NarxPlant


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
        self._views()

    def _views(self) -> None:
        h, n, t = self.h, self.n, self.theta
        self.W1 = t[: h * n].reshape(h, n)
        self.b1 = t[h * n : h * n + h]
        self.w2 = t[h * n + h : h * n + 2 * h]
        self.b2 = t[h * n + 2 * h :]

    def set_theta(self, theta: np.ndarray) -> None:
        self.theta[:] = theta

    def __call__(self, x: np.ndarray) -> float:
        return (float(self.w2 @ np.tanh(self.W1 @ x + self.b1)) + float(self.b2[0])) / self.S_y

    def grads(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """`(yhat, d yhat/dx, d yhat/d theta)`."""
        hd = np.tanh(self.W1 @ x + self.b1)
        inv = 1.0 / self.S_y
        yhat = (float(self.w2 @ hd) + float(self.b2[0])) * inv
        delta = self.w2 * (1.0 - hd * hd) * inv
        g_theta = np.concatenate((np.multiply.outer(delta, x).ravel(), delta, hd * inv, (inv,)))
        return yhat, delta @ self.W1, g_theta

    def input_gain(self, x: np.ndarray, col: int) -> float:
        """`d yhat / d x[col]`."""
        return self.value_and_gain(x, col)[1]

    def value_and_gain(self, x: np.ndarray, col: int) -> tuple[float, float]:
        """`(yhat, d yhat / d x[col])` from one pass."""
        hd = np.tanh(self.W1 @ x + self.b1)
        inv = 1.0 / self.S_y
        return (float(self.w2 @ hd) + float(self.b2[0])) * inv, float(
            (self.w2 * (1.0 - hd * hd)) @ self.W1[:, col]
        ) * inv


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
        i = 0
        self.C = t[i : i + n * dim].reshape(n, dim)
        i += n * dim
        self.centers = t[i : i + n * M].reshape(n, M)
        i += n * M
        self.width_raw = t[i : i + n * M].reshape(n, M)
        i += n * M
        self.h = t[i : i + M]
        self.refresh()

    def refresh(self) -> None:
        """Recompute what depends on the widths only; call after every change of `theta`."""
        raw = self.width_raw
        self.inv_sig = 1.0 / (self.floor + np.logaddexp(0.0, raw))  # 1 / (floor + softplus)
        self.sigmoid = 1.0 / (1.0 + np.exp(-raw))  # d softplus / d raw

    def project(self) -> None:
        """Consequents inside `[u_L, u_U]` (so is `u`, a convex combination of them); refreshes the caches."""
        np.clip(self.h, self.u_bounds[0] * self.S_u, self.u_bounds[1] * self.S_u, out=self.h)
        self.refresh()

    def _firing(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        diff = (self.C @ d)[:, None] - self.centers
        diff *= self.inv_sig  # (n, M): (z_i - zbar_il) / sigma_il
        s = np.add.reduce(diff * diff, 0)
        e = np.exp(np.minimum.reduce(s) - s)
        return diff, e / np.add.reduce(e)

    def __call__(self, d: np.ndarray) -> float:
        return float(self._firing(d)[1] @ self.h) / self.S_u

    def grads(self, d: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """`(u, du/dd, du/dtheta)`."""
        diff, phi = self._firing(d)
        ubar = float(phi @ self.h)
        A = phi * (ubar - self.h) * (2.0 / self.S_u) * diff * self.inv_sig  # du/dz_i through rule l
        dz = np.add.reduce(A, 1)
        g_theta = np.concatenate(
            (np.multiply.outer(dz, d).ravel(), -A.ravel(), (-A * diff * self.sigmoid).ravel(), phi / self.S_u)
        )
        return ubar / self.S_u, dz @ self.C, g_theta


def to_module(theta: np.ndarray, module: torch.nn.Module) -> torch.nn.Module:
    """Write a flat parameter vector back into `module`."""
    p = next(module.parameters())
    torch.nn.utils.vector_to_parameters(torch.as_tensor(theta, dtype=p.dtype), module.parameters())
    return module
