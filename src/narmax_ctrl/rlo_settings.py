"""The settings of RLO (`narmax_ctrl.rlo`) and of its swarm (`narmax_ctrl.pso`), without torch: the configuration
schema takes its defaults from them."""

from __future__ import annotations

from dataclasses import dataclass, field

PAPER = {"inertia": 1.0, "c1": 1.0, "c2": 1.0, "per_dimension": False}
CONSTRICTION = {"inertia": 0.7298, "c1": 1.49618, "c2": 1.49618, "per_dimension": True}

MODES = ("baldwinian", "lamarckian", "multistart")


@dataclass(frozen=True)
class PSOSettings:
    inertia: float = 1.0
    c1: float = 1.0
    c2: float = 1.0
    per_dimension: bool = False  # one random number per coordinate (True) or per particle (the paper)
    v_max: float | None = 0.5  # velocity clamp per coordinate; None: no clamp

    @classmethod
    def variant(cls, name: str, v_max: float | None = v_max) -> PSOSettings:
        forms = {"paper": PAPER, "constriction": CONSTRICTION}
        if name not in forms:
            raise ValueError(f"PSO variant must be one of {tuple(forms)} (got {name!r})")
        return cls(**forms[name], v_max=v_max)

    def check(self) -> None:
        if not (self.inertia >= 0 and self.c1 >= 0 and self.c2 >= 0):
            raise ValueError(f"inertia, c1, c2 must be >= 0 (got {self.inertia}, {self.c1}, {self.c2})")
        if self.v_max is not None and not self.v_max > 0:
            raise ValueError(f"v_max must be > 0 or None (got {self.v_max})")


@dataclass(frozen=True)
class RLOSettings:
    particles: int = 20
    iterations: int = 10
    epochs: int = 2  # BP epochs per particle and iteration
    lr: float = 1e-2
    #: local convergence of the winner afterwards: full-batch L-BFGS iterations (or Adam epochs, lr decaying
    #: to lr * final_lr_ratio), in chunks after each of which the best fitness so far is kept
    final_epochs: int = 500
    final_optimizer: str = "lbfgs"
    final_lr_ratio: float = 0.01
    rho: float = 0.5  # weight of the training error in Xi
    mode: str = "baldwinian"
    pso: PSOSettings = field(default_factory=PSOSettings)
    seed: int = 0

    def check(self) -> None:
        if self.final_epochs < 0 or not 0 < self.final_lr_ratio <= 1:
            raise ValueError(
                f"final_epochs must be >= 0 and final_lr_ratio in (0, 1] (got {self.final_epochs}, "
                f"{self.final_lr_ratio})"
            )
        if self.particles < 1 or self.iterations < 1 or self.epochs < 1:
            raise ValueError(
                f"particles, iterations, epochs must be >= 1 (got {self.particles}, {self.iterations}, {self.epochs})"
            )
        if not 0.0 <= self.rho <= 1.0:
            raise ValueError(f"rho must lie in [0, 1] (got {self.rho})")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0 (got {self.lr})")
        if self.final_optimizer not in ("lbfgs", "adam"):
            raise ValueError(f"final_optimizer must be 'lbfgs' or 'adam' (got {self.final_optimizer!r})")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES} (got {self.mode!r})")
        self.pso.check()
