"""`NarxPlant`: the NARMAX neural model of the plant, eqs. (28) and (30).

An MLP (default 5-8-1, tanh hidden layer, linear output) maps the scaled
regressor

    x_k = [S_u u_{k-i} for i in u_lags] + [S_y y_{k-j} for j in y_lags]

(u columns first, in the order of `u_lags`; default `u_k, u_{k-1}, u_{k-3},
y_{k-1}, y_{k-2}`) to `S_y y_k`; `forward` returns `y_k` in plant units.
Trained series-parallel (28), on measured `y` lags; `free_run` simulates in
parallel (30), feeding back its own predictions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

from .. import arguments as arg
from ..model_defaults import NARX

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "sigmoid": nn.Sigmoid}


def check_regressors(u_lags: Sequence[int], y_lags: Sequence[int], S_u: float, S_y: float) -> None:
    """The regressor (28) a plant model of either kind is built on: lags and scalers in range."""
    for name, lags, lo in (("u_lags", u_lags, 0), ("y_lags", y_lags, 1)):
        arg.require(isinstance(lags, Sequence) and not isinstance(lags, str), name, "a sequence of integers", lags,
                    TypeError)  # fmt: skip
        for i, lag in enumerate(lags):
            arg.integer(lag, f"{name}[{i}]")
        if not lags or min(lags) < lo or len(set(lags)) != len(lags):
            raise ValueError(f"{name} must be distinct integers >= {lo} (got {list(lags)})")
    arg.positive(S_u, "S_u")
    arg.positive(S_y, "S_y")


class NarxPlant(nn.Module):
    """One-step NARX predictor `yhat_k = P(x_k)` (eq. 28)."""

    kind = "network"
    output_error = False  # trained on one-step errors

    def __init__(
        self,
        u_lags: Sequence[int] = NARX.u_lags,
        y_lags: Sequence[int] = NARX.y_lags,
        hidden: int = NARX.hidden,
        S_u: float = 1.0,
        S_y: float = 1.0 / 24.0,
        activation: str = NARX.activation,
    ) -> None:
        super().__init__()
        check_regressors(u_lags, y_lags, S_u, S_y)
        arg.integer(hidden, "hidden", 1)
        arg.choice(activation, "activation", tuple(ACTIVATIONS))
        self.u_lags, self.y_lags = tuple(int(i) for i in u_lags), tuple(int(j) for j in y_lags)
        self.S_u, self.S_y = float(S_u), float(S_y)
        self.activation = activation
        self.hidden = nn.Linear(len(self.u_lags) + len(self.y_lags), hidden)
        self.act = ACTIVATIONS[activation]()
        self.out = nn.Linear(hidden, 1)

    @property
    def max_lag(self) -> int:
        return max(*self.u_lags, *self.y_lags)

    def structure(self) -> dict:
        """What a checkpoint must match to be loaded into this model."""
        return {
            "u_lags": list(self.u_lags),
            "y_lags": list(self.y_lags),
            "hidden": self.hidden.out_features,
            "S_u": self.S_u,
            "S_y": self.S_y,
            "activation": self.activation,
        }

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`(..., n_in)` scaled regressors -> `(...)` predictions `y_k` in plant units."""
        return self.out(self.act(self.hidden(x))).squeeze(-1) / self.S_y

    def one_step(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One-step predictions (28) on the regressor rows `X` (`y`, the measured outputs, unused); float64."""
        with torch.no_grad():
            return self(torch.as_tensor(X, dtype=next(self.parameters()).dtype)).double().numpy()

    def free_run(self, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
        """Parallel simulation (30) from the measured `y_init` (newest last, at least `max_lag` of them);
        returns `len(u)` entries, `y_init` first (`free_run_stacked` for one model)."""
        m = len(y_init)
        if m < self.max_lag:
            raise ValueError(f"need at least max lag = {self.max_lag} initial outputs (got {m})")
        params = {k: v.detach().unsqueeze(0) for k, v in self.named_parameters()}
        y = np.r_[np.asarray(y_init, dtype=float), np.zeros(len(u) - m)]
        yhat = free_run_stacked(params, np.asarray(u, dtype=float), y, self.u_lags, self.y_lags, self.S_u, self.S_y,
                                self.activation, start=m, bound=None)  # fmt: skip
        return np.r_[y[:m], yhat[0]]


NP_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh, "relu": lambda v: np.maximum(v, 0.0), "sigmoid": lambda v: 1 / (1 + np.exp(-v)),
}  # fmt: skip


def free_run_stacked(params: dict[str, torch.Tensor], u: np.ndarray, y: np.ndarray, u_lags: Sequence[int],
                     y_lags: Sequence[int], S_u: float, S_y: float, activation: str, start: int | None = None,
                     bound: float | None = 1e3) -> np.ndarray:  # fmt: skip
    """Parallel simulation (30) of `H` stacked `NarxPlant`s at once (NumPy float64); `(H, len(u) - start)`.

    `y[:start]` are the measured outputs it starts from (`start` defaults to the largest lag). With a
    `bound`, diverging particles saturate at `bound (max |y| + 1)`, so they score badly instead of
    overflowing (RLO's validation free run)."""
    W1 = params["hidden.weight"].detach().double().numpy()  # (H, h, n_in)
    b1 = params["hidden.bias"].detach().double().numpy()  # (H, h)
    w2 = params["out.weight"].detach().double().numpy()[:, 0]  # (H, h)
    b2 = params["out.bias"].detach().double().numpy()[:, 0]  # (H,)
    act = NP_ACTIVATIONS[activation]
    m = max(*u_lags, *y_lags) if start is None else start
    H, n = W1.shape[0], len(u)
    Wu, Wy = W1[:, :, : len(u_lags)], W1[:, :, len(u_lags) :]
    U = np.stack([S_u * np.asarray(u[m - i : n - i], dtype=float) for i in u_lags], -1)  # (n - m, n_u)
    drive = np.einsum("hjk,tk->thj", Wu, U) + b1  # (n - m, H, h): the input part of every step at once
    yh = np.empty((H, n))
    yh[:, :m] = y[:m]
    lim = np.inf if bound is None else bound * (np.max(np.abs(y)) + 1.0)
    for k in range(m, n):
        ylag = np.stack([yh[:, k - j] for j in y_lags], -1) * S_y  # (H, n_y)
        z = drive[k - m] + np.einsum("hjk,hk->hj", Wy, ylag)
        yh[:, k] = np.clip(((w2 * act(z)).sum(-1) + b2) / S_y, -lim, lim)
    return yh[:, m:]


def simulate_parallel(
    predict: Callable[[np.ndarray], float],
    u: np.ndarray,
    y_init: np.ndarray,
    u_lags: Sequence[int],
    y_lags: Sequence[int],
    S_u: float,
    S_y: float,
) -> np.ndarray:
    """Run a one-step predictor in parallel mode (30), its own predictions fed back.

    `y_init` holds the measured outputs before the first prediction (at least
    `max(y_lags)` of them, newest last); the result has `len(u)` entries:
    `y_init` first, then `yhat_k` for the remaining `k`.
    """
    u = np.asarray(u, dtype=float)
    m = len(y_init)
    if m < max(y_lags) or m < max(u_lags):
        raise ValueError(f"need at least max lag = {max(*u_lags, *y_lags)} initial outputs (got {m})")
    y = np.empty(len(u))
    y[:m] = y_init
    for k in range(m, len(u)):
        x = np.array([S_u * u[k - i] for i in u_lags] + [S_y * y[k - j] for j in y_lags])
        y[k] = predict(x)
    return y
