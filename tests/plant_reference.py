"""An independent reference for the buck converter's output (tests only).

Per hold interval the affine system is solved exactly with scipy's (batched)
`expm` of the augmented 3x3 matrix, and `w = c(R)^T x` is read *exactly* at
every instant the delayed output needs (no interpolated history). The delayed
recursion is unrolled until `zeta^j` is below 1e-15. It shares no code with
`narmax_ctrl.plants` except the parameter values.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from narmax_ctrl.plants import BuckParams


def _system(p: BuckParams, R: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Augmented matrices [[A, b], [0, 0]] for arrays of R and u, shape (n, 3, 3)."""
    den = R + p.R_C
    M = np.zeros((R.size, 3, 3))
    M[:, 0, 0] = -(p.R_L + R * p.R_C / den) / p.L - p.R_M * u / p.L
    M[:, 0, 1] = -R / (p.L * den)
    M[:, 1, 0] = R / (p.C * den)
    M[:, 1, 1] = -1.0 / (p.C * den)
    M[:, 0, 2] = ((p.V_in + p.V_D) * u - p.V_D) / p.L
    return M


def reference_output(
    u: np.ndarray, Ts: float, uncertainty: bool = True, delay: bool = True, p: BuckParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """`(v_o, x)` at t = (k+1) Ts for the input sequence `u`, from rest."""
    p = p or BuckParams()
    n = u.size
    k = np.arange(n)
    R = p.R_nom + (p.delta_amp if uncertainty else 0.0) * np.sin(2 * np.pi * (k + 0.5) * Ts / p.delta_period)
    M = _system(p, R, u)
    E = expm(M * Ts)  # (n, 3, 3)
    z = np.zeros((n + 1, 3))
    z[0, 2] = 1.0
    for i in range(n):
        z[i + 1] = E[i] @ z[i]
    x_start = z[:-1]  # augmented state at the start of each interval

    def w_at(s: np.ndarray) -> np.ndarray:
        i = np.minimum((s / Ts).astype(int), n - 1)
        dt = s - i * Ts
        zs = np.einsum("nij,nj->ni", expm(M[i] * dt[:, None, None]), x_start[i])
        Ri = R[i]
        return (Ri * p.R_C * zs[:, 0] + Ri * zs[:, 1]) / (Ri + p.R_C)

    t = (k + 1) * Ts
    xe = z[1:]  # state at the end of each interval, output map of that interval
    v = (R * p.R_C * xe[:, 0] + R * xe[:, 1]) / (R + p.R_C)
    if delay:
        s, c = t.copy(), 1.0
        while c > 1e-15:
            s = s - p.tau0 * (1 + np.sin(p.tau_omega * s))
            c *= p.zeta
            ok = s >= 0
            if not ok.any():
                break
            v[ok] += c * w_at(s[ok])
    return v, z[1:, :2]


def rich_input(n: int, Ts: float) -> np.ndarray:
    """A sine plus a square wave, inside [-0.1, 0.9]."""
    t = np.arange(n) * Ts
    return 0.4 + 0.25 * np.sin(2 * np.pi * 7 * t) + 0.2 * np.sign(np.sin(2 * np.pi * 40 * t + 0.3))
