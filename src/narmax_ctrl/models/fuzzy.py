"""`FuzzyController`: the NARMAX fuzzy inverse controller `C_F`, eqs. (6a), (7), (8).

Data vector (scaled, eq. (31)): `d = [S_y y_k, ..., S_y y_{k-p}, S_u u_{k-1}, ..., S_u u_{k-q}]`
in training (the measured `y`, eq. (6b)), with `r` in place of `y` in control
(eq. (6a)). Then

    z_i   = sum_j C_ij d_j                                   (7), n inputs
    phi_l = softmax_l( -sum_i ((z_i - zbar_il) / sigma_il)^2 )     M rules
    u     = sum_l phi_l hbar_l / S_u                         (6a)

The softmax is the normalised product of Gaussian memberships of (6a)
computed without the 0/0 of far-away inputs. Widths are kept above a floor by
their parametrisation `sigma = floor + softplus(s)`. The output is a convex
combination of the singleton consequents `hbar`, so projecting `hbar` onto
`[u_L, u_U]` (`project_`, after every optimiser step) keeps `u` inside the
bounds without clipping the gradient.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn.functional import softplus

from .. import arguments as arg
from ..model_defaults import FUZZY


class FuzzyController(nn.Module):
    """Zero-order Takagi-Sugeno controller on linear projections of the data vector."""

    def __init__(
        self,
        p: int = FUZZY.p,
        q: int = FUZZY.q,
        n: int = FUZZY.n,
        M: int = FUZZY.M,
        S_u: float = 1.0,
        S_y: float = 1.0 / 24.0,
        u_bounds: tuple[float, float] = (-1.0, 1.0),
        width_floor: float = FUZZY.width_floor,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.p, self.q = arg.integer(p, "p", 0), arg.integer(q, "q", 1)
        self.n, self.M = arg.integer(n, "n", 1), arg.integer(M, "M", 1)
        self.S_u, self.S_y = arg.positive(S_u, "S_u"), arg.positive(S_y, "S_y")
        self.u_bounds = arg.bounds(u_bounds, "u_bounds")
        self.width_floor = arg.positive(width_floor, "width_floor")
        arg.instance(generator, "generator", torch.Generator | None, "a torch.Generator or None")
        p, q, n, M = self.p, self.q, self.n, self.M
        dim = p + 1 + q
        g = generator
        self.C = nn.Parameter(torch.randn(n, dim, generator=g) / math.sqrt(dim))  # (7): [c_i0..c_ip, cbar_i1..cbar_iq]
        self.centers = nn.Parameter(torch.rand(n, M, generator=g) * 2.0 - 1.0)  # zbar_il
        self.width_raw = nn.Parameter(torch.full((n, M), math.log(math.expm1(0.5))))  # sigma ~ 0.5 + floor
        lo, hi = self.u_bounds
        mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
        self.consequents = nn.Parameter(mid + half * (torch.rand(M, generator=g) * 2.0 - 1.0))  # hbar_l

    @property
    def dim(self) -> int:
        return self.p + 1 + self.q

    def structure(self) -> dict:
        return {"p": self.p, "q": self.q, "n": self.n, "M": self.M, "S_u": self.S_u, "S_y": self.S_y,
                "u_bounds": list(self.u_bounds), "width_floor": self.width_floor}  # fmt: skip

    def widths(self) -> torch.Tensor:
        return self.width_floor + softplus(self.width_raw)

    def firing(self, d: torch.Tensor) -> torch.Tensor:
        """Normalised firing strengths `(..., M)` for scaled data vectors `(..., dim)`."""
        return self._firing_by_rule(d.reshape(-1, self.dim)).T.reshape(*d.shape[:-1], self.M)

    def _firing_by_rule(self, d: torch.Tensor) -> torch.Tensor:
        """`(M, rows)` firing strengths of `(rows, dim)` data vectors: the rows last, so that every elementwise
        operation runs along them (with the rules last, its innermost loop would be `M` long)."""
        z = (self.C @ d.T).unsqueeze(1)  # (n, 1, rows), (7)
        dist = ((z - self.centers.unsqueeze(-1)) / self.widths().unsqueeze(-1)).pow(2).sum(0)  # (M, rows)
        return torch.softmax(-dist, dim=0)

    def forward(self, d: torch.Tensor) -> torch.Tensor:
        """`(..., dim)` scaled data vectors -> `(...)` control `u_F`."""
        u = self.consequents @ self._firing_by_rule(d.reshape(-1, self.dim)) / self.S_u  # (6a)
        return u.reshape(d.shape[:-1])

    def stacked(self, params: dict[str, torch.Tensor], d: torch.Tensor) -> torch.Tensor:
        """`forward` of `H` controllers of this structure at once, their parameters stacked (`(H, ...)`, as
        `rlo.StackedModules` holds them): `(H, ...)`, the numbers and gradients of `forward` under `vmap`
        (the same batched kernels, without `vmap`'s cost per call)."""
        rows = d.reshape(-1, self.dim)
        z = (params["C"] @ rows.T).unsqueeze(2)  # (H, n, 1, rows), (7)
        widths = self.width_floor + softplus(params["width_raw"])
        dist = ((z - params["centers"].unsqueeze(-1)) / widths.unsqueeze(-1)).pow(2).sum(1)  # (H, M, rows)
        u = (params["consequents"].unsqueeze(1) @ torch.softmax(-dist, dim=1)).squeeze(1) / self.S_u  # (6a)
        return u.reshape(len(u), *d.shape[:-1])

    @torch.no_grad()
    def project_(self) -> None:
        """Keep the consequents (hence `u`) inside `[u_L, u_U]`."""
        self.consequents.clamp_(self.u_bounds[0] * self.S_u, self.u_bounds[1] * self.S_u)
