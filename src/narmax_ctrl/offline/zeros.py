"""The zeros of the polynomial model's input polynomial `b(z) = sum_i (d yhat_k / d u_{k-i}) z^-i`: the poles
of its inverse controller, which the selection keeps within `max_zero` (`structure`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def gradient_map(cands: Sequence[tuple[int, ...]], n_u: int) -> list[list[tuple[int, int]]]:
    """For each candidate, its derivatives by the input columns `0..n_u-1` as `(column, candidate)` pairs:
    d(x_a x_b ...)/dx_i is a lower-degree candidate (the product without one factor `i`), once per factor."""
    pos = {c: j for j, c in enumerate(cands)}
    return [[(i, pos[c[:p] + c[p + 1 :]]) for p, i in enumerate(c) if i < n_u] for c in cands]


def input_polynomial(P: np.ndarray, grads: list[list[tuple[int, int]]], cols: Sequence[int], theta: np.ndarray,
                     n_u: int) -> np.ndarray:  # fmt: skip
    """`(rows, n_u)` coefficients `b_i = d yhat / d u_{k-i}` of the model `theta` on the candidates `cols`,
    at each row of the candidate features `P`."""
    M = np.zeros((P.shape[1], n_u))
    for j, th in zip(cols, theta, strict=True):
        for i, rest in grads[j]:
            M[rest, i] += th
    used = np.flatnonzero(M.any(1))
    return P[:, used] @ M[used]


def zeros_within(B: np.ndarray, rho: float) -> np.ndarray:
    """Per row: do all zeros of `b(z) = sum_i B_i z^-i` lie strictly within radius `rho`? The Schur-Cohn
    step-down test on `B_i rho^-i`. A row with `B_0 = 0` fails: the controller's gain is zero there."""
    nz = np.flatnonzero(B.any(0))
    if nz.size == 0 or nz[-1] == 0:
        return np.ones(len(B), dtype=bool)
    c = B[:, : nz[-1] + 1] * rho ** -np.arange(nz[-1] + 1)
    ok = c[:, 0] != 0
    with np.errstate(all="ignore"):
        a = c / c[:, :1]
        for m in range(c.shape[1] - 1, 0, -1):
            k = a[:, m : m + 1]
            ok &= np.abs(k[:, 0]) < 1
            a = (a[:, :m] - k * a[:, m:0:-1]) / (1 - k * k)
    return ok


def zero_radius(B: np.ndarray) -> np.ndarray:
    """Per row, the largest |zero| of `b(z) = sum_i B_i z^-i` (the companion matrix's eigenvalues; `inf`
    where `B_0 = 0`, which no inverse survives): the radius of the inverse controller's poles. Reported once
    per model; the selection's many tests use `zeros_within` (Schur-Cohn, about 20x faster on 12,000 rows)."""
    n = int(np.flatnonzero(B.any(0))[-1]) if B.any() else 0
    ok = B[:, 0] != 0
    out = np.where(ok, 0.0, np.inf)
    if n and ok.any():
        comp = np.zeros((int(ok.sum()), n, n))
        comp[:, 0, :] = -B[ok, 1 : n + 1] / B[ok, :1]
        comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        out[ok] = np.abs(np.linalg.eigvals(comp)).max(-1)
    return out
