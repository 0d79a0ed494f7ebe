"""The closed-form matrix exponential of a 2x2 matrix: the exact ZOH step of the buck converter's LC state."""

from __future__ import annotations

import math


def expm2(m11: float, m12: float, m21: float, m22: float) -> tuple[float, float, float, float]:
    """Closed-form `exp(M)` of a real 2x2 matrix, row-major.

    With `s = tr(M)/2` and `N = M - s I` (trace zero, so `N^2 = q I`,
    `q = n11^2 + m12 m21`): `exp(M) = e^s (cosh(sqrt q) I + sinh(sqrt q)/sqrt q N)`,
    read as cos/sin when `q < 0`.
    """
    s = 0.5 * (m11 + m22)
    n11 = m11 - s
    q = n11 * n11 + m12 * m21
    if q < 0.0:
        r = math.sqrt(-q)
        ch, sh = math.cos(r), math.sin(r) / r
    elif q > 0.0:
        r = math.sqrt(q)
        ch, sh = math.cosh(r), math.sinh(r) / r
    else:
        ch, sh = 1.0, 1.0
    es = math.exp(s)
    return es * (ch + sh * n11), es * sh * m12, es * sh * m21, es * (ch - sh * n11)
