"""`PolyNarx`: a polynomial NARMAX model, the classical alternative to the network of eq. (28).

    yhat_k = (sum_t theta_t phi_t(x_k) + sum_j (c_j + sum_i c_ij S_u u_{k-i}) e_{k-j}) / S_y

`x_k` is the scaled regressor of `NarxPlant` (u columns first, then y columns); each process term
`phi_t` is a product of at most `degree` of its entries (the empty product is the constant). The
noise (moving-average) part uses the past one-step residuals `e = S_y (y - yhat)`, alone (`c_j`,
`j` in `noise_lags`) and times the input (`c_ij`, `i` in `noise_u_lags`: measurement noise on the
output of a bilinear plant enters its one-step equation as `u e` products). It serves one-step
prediction and unbiased estimation (extended least squares), and is zero in a free run (30), where
no residual is known. The terms and their coefficients come from
`offline.structure` (forward selection by error-reduction ratio, then least squares).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from .narx import check_regressors


def term_index(terms: Sequence[Sequence[int]], n_in: int) -> np.ndarray:
    """`(T, D)` int array of the terms' regressor columns, padded with `-1` (no factor)."""
    D = max([len(t) for t in terms] + [1])
    out = np.full((len(terms), D), -1, dtype=np.int64)
    for row, t in enumerate(terms):
        if any(not 0 <= int(i) < n_in for i in t):
            raise ValueError(f"terms: column out of range 0..{n_in - 1} in {list(t)}")
        out[row, : len(t)] = sorted(int(i) for i in t)
    return out


def features(X: np.ndarray, index: np.ndarray) -> np.ndarray:
    """`(..., T)` products `phi_t(x)` for `(..., n_in)` regressors (`index` from `term_index`)."""
    Xp = np.concatenate([X, np.ones((*X.shape[:-1], 1))], -1)  # column -1 is the constant 1
    return Xp[..., index].prod(-1)


def polyval(a: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """`sum_m a[..., m] v^m` by Horner's rule (`a` from `PolyNarx.in_column`, broadcast against `v`)."""
    out = a[..., -1]
    for m in range(a.shape[-1] - 2, -1, -1):
        out = out * v + a[..., m]
    return out


class PolyNarx(nn.Module):
    """Polynomial NARMAX one-step predictor; the interface of `NarxPlant` (lags, scalers, `free_run`)."""

    kind = "polynomial"

    def __init__(
        self,
        u_lags: Sequence[int],
        y_lags: Sequence[int],
        terms: Sequence[Sequence[int]],
        S_u: float = 1.0,
        S_y: float = 1.0,
        noise_lags: Sequence[int] = (),
        noise_u_lags: Sequence[int] = (),
        output_error: bool = False,
    ) -> None:
        super().__init__()
        check_regressors(u_lags, y_lags, S_u, S_y)
        if not terms:
            raise ValueError("terms must name at least one term")
        if noise_lags and (min(noise_lags) < 1 or len(set(noise_lags)) != len(noise_lags)):
            raise ValueError(f"noise_lags must be distinct integers >= 1 (got {list(noise_lags)})")
        self.u_lags, self.y_lags = tuple(int(i) for i in u_lags), tuple(int(j) for j in y_lags)
        self.S_u, self.S_y = float(S_u), float(S_y)
        self.terms = [sorted(int(i) for i in t) for t in terms]
        distinct = len(set(noise_u_lags)) == len(noise_u_lags)
        if noise_u_lags and not (noise_lags and set(noise_u_lags) <= set(u_lags) and distinct):
            raise ValueError(f"noise_u_lags must be distinct lags of u_lags {list(u_lags)} and need noise_lags "
                             f"(got {list(noise_u_lags)} with noise_lags {list(noise_lags)})")  # fmt: skip
        if output_error and noise_lags:
            raise ValueError("an output-error model has no noise terms (noise_lags must be empty)")
        #: the coefficients minimise the free-run error (`offline.estimation.output_error`): the model's
        #: prediction errors, which validation tests, are its free-run residuals
        self.output_error = bool(output_error)
        self.noise_lags = tuple(int(j) for j in noise_lags)
        self.noise_u_lags = tuple(int(i) for i in noise_u_lags)
        self.index = term_index(self.terms, len(self.u_lags) + len(self.y_lags))
        self.register_buffer("_index_t", torch.as_tensor(self.index), persistent=False)  # forward's gather
        self.theta = nn.Parameter(torch.zeros(len(self.terms), dtype=torch.float64))
        # c_j, then c_ij by i (the order of noise_u_lags), j within
        n_noise = len(self.noise_lags) * (1 + len(self.noise_u_lags))
        self.register_buffer("noise", torch.zeros(n_noise, dtype=torch.float64))

    @property
    def max_lag(self) -> int:
        return max(*self.u_lags, *self.y_lags)

    @property
    def degree(self) -> int:
        return max(len(t) for t in self.terms)

    def structure(self) -> dict:
        """What a checkpoint must match to be loaded into this model (and what rebuilds it)."""
        flag = {"output_error": True} if self.output_error else {}  # absent otherwise: older checkpoints match
        return {"kind": self.kind, "u_lags": list(self.u_lags), "y_lags": list(self.y_lags), "terms": self.terms,
                "S_u": self.S_u, "S_y": self.S_y, "noise_lags": list(self.noise_lags),
                "noise_u_lags": list(self.noise_u_lags)} | flag  # fmt: skip

    def describe(self) -> list[str]:
        """The terms in words, `u(k-1)*y(k-2)`, in the order of `theta`."""
        names = [f"u(k-{i})" if i else "u(k)" for i in self.u_lags] + [f"y(k-{j})" for j in self.y_lags]
        return ["*".join(names[i] for i in t) or "1" for t in self.terms]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`(..., n_in)` scaled regressors -> `(...)` process-part predictions `y_k` in plant units."""
        xp = torch.cat([x, torch.ones_like(x[..., :1])], -1)
        phi = xp[..., self._index_t].prod(-1)
        return (phi @ self.theta.to(x.dtype)) / self.S_y

    def in_column(self, x: torch.Tensor, col: int) -> torch.Tensor:
        """`(..., degree + 1)` coefficients `a_m` of the prediction as a polynomial in the regressor column
        `col`, the others held at `x`: `forward(x with x_col = v) = sum_m a_m v^m` (`polyval`)."""
        hit = self._index_t == col
        rest = torch.where(hit, -1, self._index_t)  # col's factors replaced by the constant 1
        xp = torch.cat([x, torch.ones_like(x[..., :1])], -1)
        f = xp[..., rest].prod(-1) * self.theta.to(x.dtype) / self.S_y  # (..., T)
        power = hit.sum(-1)  # each term's power of x_col
        return f @ (power[:, None] == torch.arange(self.degree + 1)).to(x.dtype)

    def one_step(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One-step predictions of one contiguous run (rows `X`, measured `y` on them), the noise part
        fed by its own residuals: `e_k = w_k - sum_j a_j(k) e_{k-j}`, `w = S_y y - phi theta`, with
        `a_j(k) = c_j + sum_i c_ij x_{k,i}` (a fixed filter, `lfilter`, without `noise_u_lags`)."""
        X = np.asarray(X, dtype=float)
        f = features(X, self.index) @ self.theta.detach().double().numpy()
        if not self.noise_lags:
            return f / self.S_y
        w = self.S_y * np.asarray(y, dtype=float) - f
        c = self.noise.double().numpy().reshape(1 + len(self.noise_u_lags), len(self.noise_lags))
        if not self.noise_u_lags:
            a = np.zeros(max(self.noise_lags) + 1)
            a[0] = 1.0
            a[list(self.noise_lags)] = c[0]
            from scipy.signal import lfilter  # on use: a model without noise terms needs no scipy.signal

            e = lfilter([1.0], a, w)
        else:
            cols = [self.u_lags.index(i) for i in self.noise_u_lags]
            A = c[0] + X[:, cols] @ c[1:]  # (rows, n_noise_lags): a_j(k)
            e = np.zeros_like(w)
            for k in range(len(w)):
                e[k] = w[k] - sum(A[k, n] * e[k - j] for n, j in enumerate(self.noise_lags) if k >= j)
        return (self.S_y * np.asarray(y, dtype=float) - e) / self.S_y

    def free_run(self, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
        """Parallel simulation (30) from the measured `y_init` (newest last, at least `max_lag` of them);
        `len(u)` entries, `y_init` first. The noise part is zero. A diverging run goes to inf / nan, silently."""
        m = len(y_init)
        if m < self.max_lag:
            raise ValueError(f"need at least max lag = {self.max_lag} initial outputs (got {m})")
        theta = self.theta.detach().double().numpy()[None]
        with np.errstate(all="ignore"):  # a diverging run overflows: reported by `validation.divergence`
            y = free_run_poly(theta, self.index, np.asarray(u, dtype=float), np.asarray(y_init, dtype=float),
                              self.u_lags, self.y_lags, self.S_u, self.S_y, bound=None)[0]  # fmt: skip
        return np.r_[np.asarray(y_init, dtype=float), y]


#: `free_run_poly`'s default `bound`: a diverging run saturates at this many times `max |y_init| + 1`
SATURATION = 1e3


def free_run_poly(thetas: np.ndarray, index: np.ndarray, u: np.ndarray, y_init: np.ndarray, u_lags: Sequence[int],
                  y_lags: Sequence[int], S_u: float, S_y: float,
                  bound: float | None = SATURATION) -> np.ndarray:  # fmt: skip
    """Parallel simulation (30) of `H` polynomial models sharing the term set `index` (coefficients
    `thetas`, `(H, T)`) from `y_init`; `(H, len(u) - len(y_init))`. With a `bound`, a diverging model
    saturates at `bound (max |y_init| + 1)` instead of overflowing."""
    H = thetas.shape[0]
    lim = np.inf if bound is None else bound * (np.max(np.abs(y_init)) + 1.0)
    return free_runs(thetas, index, np.tile(u, (H, 1)), np.tile(y_init, (H, 1)), u_lags, y_lags, S_u, S_y,
                     np.full(H, lim))  # fmt: skip


def free_runs(thetas: np.ndarray, index: np.ndarray, U: np.ndarray, Y0: np.ndarray, u_lags: Sequence[int],
              y_lags: Sequence[int], S_u: float, S_y: float, limits: np.ndarray) -> np.ndarray:  # fmt: skip
    """`R` parallel simulations (30) in one loop over time: run `r` the coefficients `thetas[r]` (`(R, T)`, on
    the terms `index`) driven by `U[r]` (`(R, n)`) from the outputs `Y0[r]` (`(R, m)`), saturated at
    `+/- limits[r]`; `(R, n - m)`. Each run's numbers are those of its own loop: the same products, the
    same sum over the terms."""
    (R, n), m, nu = U.shape, Y0.shape[1], len(u_lags)
    yh = np.empty((R, n))
    yh[:, :m] = Y0
    Ul = S_u * U[:, np.arange(m, n)[:, None] - np.asarray(u_lags)]  # (R, n - m, n_u): S_u u_{k-i}
    yl = np.asarray(y_lags)
    Xp = np.ones((R, nu + len(yl) + 1))  # the regressor, its last column the constant 1
    lo, hi = -limits, limits
    for k in range(m, n):
        Xp[:, :nu] = Ul[:, k - m]
        np.multiply(yh[:, k - yl], S_y, out=Xp[:, nu:-1])
        yh[:, k] = np.clip((Xp[:, index].prod(-1) * thetas).sum(-1) / S_y, lo, hi)
    return yh[:, m:]
