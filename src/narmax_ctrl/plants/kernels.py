"""Compiled (numba) step of the buck converter: the exact ZOH sub-steps and the delayed output, in one call.

The delayed output is `DelayedOutput.output` (`delay.py`) operation by operation, specialised to the
converter's `tau(t) = tau0 (1 + sin(omega t))`, and the matrix exponential is `expm2.expm2`, so the numbers
equal those of the interpreted code to the last bit (`buck_step.py_func` runs this code interpreted).
Interpreted, a period costs about twenty Python calls; compiled, one. The signatures are explicit, so
importing the module compiles (or, with `cache=True`, loads) the machine code outside any timed loop.
"""

from __future__ import annotations

import math

from numba import njit

from .expm2 import expm2 as _expm2

expm2 = njit("UniTuple(float64, 4)(float64, float64, float64, float64)", cache=True)(_expm2)

#: slots of the parameter vector of `buck_step`
(P_L, P_C, P_R_L, P_R_C, P_R_M, P_V_D, P_H, P_ZETA, P_TAU0, P_TAU_OMEGA, N_PAR) = range(11)


@njit("float64(float64[:, ::1], int64, float64, float64, float64, float64, int64, float64, float64)", cache=True)
def delayed_output(buf, newest, h, t, w_t, zeta, n_terms, tau0, tau_omega):
    """`DelayedOutput.output` for `tau(s) = tau0 (1 + sin(tau_omega s))`: `v(t)` given `w(t)` and the history
    `buf` (rows `w`, slope from the left, slope to the right; `newest` the index of the newest point)."""
    v = w_t
    if n_terms == 0 or newest == 0:
        return v
    n = buf.shape[1]
    W, DL, DR = buf[0], buf[1], buf[2]
    s, c = t, 1.0
    for _ in range(n_terms):
        s -= tau0 * (1.0 + math.sin(tau_omega * s))
        if s < 0.0:
            break
        c *= zeta
        q = s / h
        i = int(q)
        if i >= newest:  # s at (or rounding past) the newest point
            i = newest - 1
        th = q - i
        a, b = i % n, (i + 1) % n
        th2 = th * th
        th3 = th2 * th
        v += c * (
            (2.0 * th3 - 3.0 * th2 + 1.0) * W[a]
            + (th3 - 2.0 * th2 + th) * h * DR[a]
            + (3.0 * th2 - 2.0 * th3) * W[b]
            + (th3 - th2) * h * DL[b]
        )
    return v


@njit("UniTuple(float64, 4)(float64[::1], float64[:, ::1], int64, int64, int64, float64, float64, float64, float64, "
      "float64, float64)", cache=True)  # fmt: skip
def buck_step(par, buf, newest, n_sub, n_terms, u, R, V_in, t_end, x1, x2):
    """One period of `BuckConverter` with the zoh integrator from the state `[x1, x2] = [i_L, v_C]`, over `n_sub`
    history points (appended to `buf` after `newest`), `R` and `V_in` frozen at mid-interval. Returns the
    output `v(t_end)` (the undelayed `w` where `zeta = 0`), the new state and the new `w`."""
    L, C, R_L, R_C, R_M, V_D, h = par[P_L], par[P_C], par[P_R_L], par[P_R_C], par[P_R_M], par[P_V_D], par[P_H]
    n = buf.shape[1]
    W, DL, DR = buf[0], buf[1], buf[2]
    den = R + R_C
    a11 = -(R_L + R * R_C / den + R_M * u) / L
    a12 = -R / (L * den)
    a21 = R / (C * den)
    a22 = -1.0 / (C * den)
    b1 = ((V_in + V_D) * u - V_D) / L
    det = a11 * a22 - a12 * a21
    xs1, xs2 = -a22 * b1 / det, a21 * b1 / det  # x_ss = -A^{-1} [b1, 0]
    e11, e12, e21, e22 = expm2(a11 * h, a12 * h, a21 * h, a22 * h)
    c1, c2 = R * R_C / den, R / den
    g1, g2 = c1 * a11 + c2 * a21, c1 * a12 + c2 * a22  # w' = c^T A (x - x_ss)
    d1, d2 = x1 - xs1, x2 - xs2
    DR[newest % n] = g1 * d1 + g2 * d2  # the slope leaving the newest point (the input changes there)
    w = 0.0
    i = newest
    for _ in range(n_sub):
        d1, d2 = e11 * d1 + e12 * d2, e21 * d1 + e22 * d2
        w = c1 * (xs1 + d1) + c2 * (xs2 + d2)
        i += 1
        j = i % n
        W[j] = w
        DL[j] = DR[j] = g1 * d1 + g2 * d2
    zeta = par[P_ZETA]
    v = w if zeta == 0.0 else delayed_output(buf, i, h, t_end, w, zeta, n_terms, par[P_TAU0], par[P_TAU_OMEGA])
    return v, xs1 + d1, xs2 + d2, w
