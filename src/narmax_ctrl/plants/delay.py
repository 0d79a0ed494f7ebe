"""Neutral-type delayed output `v(t) = w(t) + zeta * v(t - tau(t))`, `v = 0` for `t < 0`.

The state of the plant does not depend on `v`, so `v` at any instant follows
from the undelayed part `w` alone by unrolling the recursion:

    v(t) = sum_j zeta^j w(s_j),   s_0 = t,  s_{j+1} = s_j - tau(s_j),

stopping when `s_j < 0` or `zeta^j` falls below a relative tolerance. `w` is
kept on a fine uniform grid (spacing `h`) with its one-sided derivatives, and
read between grid points by cubic Hermite interpolation, which is accurate to
`O(h^4)` where a linear read of `v` at the sample instants is `O(Ts^2)` (about
0.05 V off for the buck converter, eq. (1b)). The recursion stays well posed
when `tau -> 0`: every term then reads `w(t)` and the sum tends to
`w / (1 - zeta)`.

The methods here are the reference (and the `solve_ivp` integrator's path);
the buck converter's default step reads and writes the same arrays in
compiled code (`kernels.py`, the same arithmetic).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def unrolled_terms(zeta: float, rtol: float) -> int:
    """Terms of the unrolled sum after `w(t)` itself: the first `n` with `zeta^n < rtol`."""
    if not 0.0 <= zeta < 1.0:
        raise ValueError(f"zeta must lie in [0, 1) (got {zeta})")
    if not 0.0 < rtol < 1.0:
        raise ValueError(f"delay_rtol must lie in (0, 1) (got {rtol})")
    return 0 if zeta == 0.0 else math.ceil(math.log(rtol) / math.log(zeta))


class DelayedOutput:
    """Ring-buffered history of `w` on the grid `t_i = i h`, and the unrolled `v(t)`."""

    def __init__(
        self,
        h: float,
        zeta: float,
        tau: Callable[[float], float],
        tau_max: float,
        rtol: float = 1e-9,
    ) -> None:
        if not h > 0:
            raise ValueError(f"history step must be > 0 (got {h})")
        self.h = float(h)
        self.zeta = float(zeta)
        self._tau = tau
        self.n_terms = unrolled_terms(zeta, rtol)
        # the unrolled chain reaches back at most n_terms * tau_max
        self.size = math.ceil(self.n_terms * tau_max / self.h) + 4
        #: the ring buffer, one row each: `w`, its slope arriving at a point (from the left), its slope leaving it
        #: (to the right); an array, so that a compiled step (`plants/kernels.py`) can write it in place
        self.buf = np.zeros((3, self.size))
        self._w, self._dl, self._dr = self.buf
        #: the index of the newest grid point (`t_newest = newest h`)
        self.newest = 0

    def reset(self, w0: float) -> None:
        """Start a new history at `t = 0` with `w(0) = w0`."""
        self._w[0] = float(w0)
        self._dl[0] = self._dr[0] = 0.0
        self.newest = 0

    def set_right_slope(self, dw: float) -> None:
        """Slope of `w` leaving the newest point (the input changes there)."""
        self._dr[self.newest % self.size] = dw

    def append(self, w: float, dw: float) -> None:
        """Add the next grid point `w(t_{i+1})` with its slope."""
        self.newest += 1
        j = self.newest % self.size
        self._w[j] = w
        self._dl[j] = self._dr[j] = dw

    def w_at(self, s: float) -> float:
        """`w(s)` for `0 <= s <= t_newest` by cubic Hermite interpolation."""
        h = self.h
        q = s / h
        i = int(q)
        if i >= self.newest:  # s at (or rounding past) the newest point
            i = self.newest - 1
        th = q - i
        n = self.size
        a, b = i % n, (i + 1) % n
        th2 = th * th
        th3 = th2 * th
        return float(
            (2.0 * th3 - 3.0 * th2 + 1.0) * self._w[a]
            + (th3 - 2.0 * th2 + th) * h * self._dr[a]
            + (3.0 * th2 - 2.0 * th3) * self._w[b]
            + (th3 - th2) * h * self._dl[b]
        )

    def output(self, t: float, w_t: float) -> float:
        """`v(t)` given `w(t)`; `t` must be the newest grid instant or earlier."""
        v = w_t
        if self.n_terms == 0 or self.newest == 0:
            return v
        tau, zeta, w_at = self._tau, self.zeta, self.w_at
        s, c = t, 1.0
        for _ in range(self.n_terms):
            s -= tau(s)
            if s < 0.0:
                break
            c *= zeta
            v += c * w_at(s)
        return v
