"""Particle swarm optimisation, eqs. (32)-(33), on a `(H, D)` tensor of positions (maximises fitness).

    v_i <- w v_i + c1 g1_i (p_i - x_i) + c2 g2_i (G - x_i)        (32)
    x_i <- x_i + v_i                                              (33)

The paper's form (`variant="paper"`) has no inertia (`w = 1`), coefficients
1 and one random number per particle, which alone does not converge (the
velocity grows without bound), so it comes with a velocity clamp `|v| <=
v_max`. The standard constriction form of Clerc and Kennedy is `w = 0.7298,
c1 = c2 = 1.49618` with per-dimension random numbers.
"""

from __future__ import annotations

import torch

from .rlo_settings import PSOSettings


class Swarm:
    """Positions, velocities and the personal / global bests of `H` particles."""

    def __init__(self, x0: torch.Tensor, settings: PSOSettings, generator: torch.Generator | None = None) -> None:
        settings.check()
        if x0.ndim != 2:
            raise ValueError(f"positions must be (H, D) (got shape {tuple(x0.shape)})")
        self.s, self.g = settings, generator
        self.x = x0.clone()
        self.v = torch.zeros_like(x0)
        self.pbest_x = x0.clone()
        self.pbest_f = torch.full((x0.shape[0],), -torch.inf, dtype=x0.dtype)
        self.gbest_i = 0  # index of the particle whose personal best is the global best

    @property
    def gbest_x(self) -> torch.Tensor:
        return self.pbest_x[self.gbest_i]

    @property
    def gbest_f(self) -> float:
        return float(self.pbest_f[self.gbest_i])

    def tell(self, fitness: torch.Tensor) -> torch.Tensor:
        """Record the fitness of the current positions; returns the mask of improved personal bests."""
        better = fitness > self.pbest_f
        self.pbest_x[better] = self.x[better]
        self.pbest_f[better] = fitness[better]
        self.gbest_i = int(torch.argmax(self.pbest_f))
        return better

    def _random(self) -> torch.Tensor:
        H, D = self.x.shape
        shape = (H, D) if self.s.per_dimension else (H, 1)
        return torch.rand(shape, generator=self.g, dtype=self.x.dtype)

    def step(self) -> None:
        """Move every particle once, eqs. (32)-(33)."""
        s = self.s
        self.v = (
            s.inertia * self.v
            + s.c1 * self._random() * (self.pbest_x - self.x)
            + s.c2 * self._random() * (self.gbest_x - self.x)
        )
        if s.v_max is not None:
            self.v.clamp_(-s.v_max, s.v_max)
        self.x = self.x + self.v


def minimise(f, x0: torch.Tensor, settings: PSOSettings, iterations: int, generator=None) -> tuple[torch.Tensor, float]:
    """Plain PSO on `f: (H, D) -> (H,)` costs (no refinement); returns the best position and cost."""
    swarm = Swarm(x0, settings, generator)
    for _ in range(iterations):
        swarm.tell(-f(swarm.x))
        swarm.step()
    swarm.tell(-f(swarm.x))
    return swarm.gbest_x.clone(), -swarm.gbest_f
