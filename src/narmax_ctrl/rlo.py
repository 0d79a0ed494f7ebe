"""RLO: PSO-seeded back-propagation restarts (text after eqs. (32)-(33)).

A swarm of `H` particles, each a full parameter vector of one model. Every
iteration each particle is refined by a few BP epochs and scored by the
fitness `1 / (Xi + 0.01)`, `Xi = rho Xi_1 + (1 - rho) Xi_2`, with `Xi_1`,
`Xi_2` the *mean* absolute errors (in the model's output units: volts for the
plant model, duty ratio for the controller; the paper says "total", but only
a mean makes the 0.01 a meaningful floor) on the training and validation
parts. Personal and global bests follow the fitness; the best refined
parameters seen win.

- `baldwinian` (default): a particle keeps its PSO position; the refined
  weights only score it.
- `lamarckian`: the refined weights are written back into the position.
- `multistart`: no PSO moves; `H` independent BP runs from random starts (the
  baseline PSO has to beat).

All particles train at once: the `H` copies are one stacked model evaluated
with `torch.func.vmap` (or the module's own batched `stacked` forward, the
same numbers), so a swarm costs a small multiple of one model.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.func import functional_call, stack_module_state, vmap
from tqdm.auto import tqdm

from .optimizers import Adam, lbfgs_b
from .pso import Swarm
from .rlo_settings import MODES, RLOSettings  # noqa: F401  MODES: the modes RLOSettings.mode takes, as rlo.MODES

log = logging.getLogger(__name__)

#: the correction pairs the final L-BFGS-B keeps
LBFGS_HISTORY = 50


class StackedModules:
    """`H` models of one architecture as stacked parameters `(H, ...)`, called through `vmap`."""

    def __init__(self, modules: list[nn.Module]) -> None:
        params, _ = stack_module_state(modules)
        self.template = copy.deepcopy(modules[0])
        self.base = copy.deepcopy(modules[0]).to("meta")
        self.params = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
        self.H = len(modules)
        self._shapes = {k: v.shape[1:] for k, v in self.params.items()}

    def __call__(self, *args: torch.Tensor) -> torch.Tensor:
        """The same inputs through every model: `(H, ...)` outputs; through the module's own `stacked(params,
        *args)` where it has one (`FuzzyController.stacked`: `vmap`'s numbers without its cost per call)."""
        if (stacked := getattr(self.template, "stacked", None)) is not None:
            return stacked(self.params, *args)

        def one(p: dict[str, torch.Tensor], *a: torch.Tensor) -> torch.Tensor:
            return functional_call(self.base, p, a)

        return vmap(one, in_dims=(0, *([None] * len(args))))(self.params, *args)

    def flat(self) -> torch.Tensor:
        """Positions `(H, D)`."""
        return torch.cat([v.detach().reshape(self.H, -1) for v in self.params.values()], dim=1)

    def load_flat(self, x: torch.Tensor) -> None:
        i = 0
        with torch.no_grad():
            for k, v in self.params.items():
                n = v[0].numel()
                v.copy_(x[:, i : i + n].reshape(self.H, *self._shapes[k]))
                i += n

    def module(self, x: torch.Tensor) -> nn.Module:
        """A standalone copy of the architecture holding the flat parameter vector `x` `(D,)`."""
        m = copy.deepcopy(self.template)
        i = 0
        with torch.no_grad():
            for k, shape in self._shapes.items():
                n = shape.numel()
                m.get_parameter(k).copy_(x[i : i + n].reshape(shape))
                i += n
        return m


class Problem(ABC):
    """What RLO trains: a model family, its mini-batches, loss and errors."""

    @abstractmethod
    def make(self, generator: torch.Generator) -> nn.Module:
        """A freshly initialised model."""

    @abstractmethod
    def batches(self) -> Iterable[Any]:
        """One epoch of training mini-batches."""

    @abstractmethod
    def loss(self, models: StackedModules, batch: Any) -> torch.Tensor:
        """Per-model training loss `(H,)` on one batch."""

    @abstractmethod
    def mae(self, models: StackedModules, part: str) -> torch.Tensor:
        """Per-model mean absolute error `(H,)` on `part` in {'train', 'val'}."""

    def bounds(self) -> dict[str, tuple[float, float]]:
        """The box every element of a named parameter keeps to (default: none)."""
        return {}

    def project(self, params: dict[str, torch.Tensor]) -> None:
        """Keep parameters feasible after an optimiser step: each clipped to its `bounds`."""
        for name, (lo, hi) in self.bounds().items():
            params[name].data.clamp_(lo, hi)

    def finish(self, model: nn.Module) -> nn.Module:
        """The trained model as the caller uses it (default: as trained; a problem that trains in its own
        coordinates maps it back)."""
        return model

    def full_batches(self) -> Iterable[tuple[Any, float]]:
        """The whole training set as `(batch, weight)` pairs whose weighted losses sum to the mean loss
        (default: the mini-batches, weighted by count)."""
        batches = list(self.batches())
        return [(b, 1.0 / len(batches)) for b in batches]


@dataclass
class RLOResult:
    model: nn.Module  # the best refined parameters
    fitness: float
    history: list[dict[str, float]]  # per iteration: best so far and the swarm's spread
    epoch_losses: list[float]  # mean training loss over the swarm, per epoch
    fit_s: float
    interrupted: bool = False  # Ctrl-C: the best parameters up to then


def fitness(xi1: torch.Tensor, xi2: torch.Tensor, rho: float) -> torch.Tensor:
    """`1 / (Xi + 0.01)`, `Xi = rho Xi_1 + (1 - rho) Xi_2`."""
    return 1.0 / (rho * xi1 + (1.0 - rho) * xi2 + 0.01)


def train(problem: Problem, s: RLOSettings, progress: bool = False, name: str = "rlo") -> RLOResult:
    """Run RLO; returns the best refined model."""
    s.check()
    t0 = time.perf_counter()
    g = torch.Generator().manual_seed(s.seed)
    models = StackedModules([problem.make(g) for _ in range(s.particles)])
    with torch.no_grad():
        problem.project(models.params)  # feasible starting points
    swarm = Swarm(models.flat(), s.pso, generator=g)
    history: list[dict[str, float]] = []
    epoch_losses: list[float] = []
    bar = tqdm(total=s.iterations * s.epochs, desc=name, disable=None if progress else True, leave=False)
    best = _Best(-float("inf"), models.flat()[0].clone())
    try:
        _iterate(problem, s, models, swarm, best, history, epoch_losses, bar, name)
        interrupted = False
    except KeyboardInterrupt:
        interrupted = True
        log.warning("%s: interrupted after %d of %d iterations", name, len(history), s.iterations)
    bar.close()
    model, best_f = models.module(best.x), best.f
    if s.final_epochs and not interrupted:
        model, best_f, interrupted = _converge(problem, model, best_f, s, epoch_losses)
        if interrupted:
            log.warning("%s: interrupted in the final convergence", name)
    return RLOResult(problem.finish(model), best_f, history, epoch_losses, time.perf_counter() - t0, interrupted)


@dataclass
class _Best:
    """The best refined parameters seen so far and their fitness."""

    f: float
    x: torch.Tensor


def _iterate(
    problem: Problem,
    s: RLOSettings,
    models: StackedModules,
    swarm: Swarm,
    best: _Best,
    history: list[dict[str, float]],
    epoch_losses: list[float],
    bar: Any,
    name: str,
) -> None:
    """The PSO iterations (32)-(33), each particle refined by BP and scored."""
    for it in range(s.iterations):
        if s.mode != "multistart":
            models.load_flat(swarm.x)
            problem.project(models.params)
        opt = Adam(models.params.values(), lr=s.lr)
        for _ in range(s.epochs):
            epoch_losses.append(_epoch(problem, models, opt))
            bar.update(1)
        with torch.no_grad():
            f = fitness(problem.mae(models, "train"), problem.mae(models, "val"), s.rho)
        f = f.to(swarm.pbest_f.dtype)
        f = torch.where(torch.isfinite(f), f, torch.zeros_like(f))
        refined = models.flat()
        i_best = int(torch.argmax(f))
        if float(f[i_best]) > best.f:
            best.f, best.x = float(f[i_best]), refined[i_best].clone()
        if s.mode == "lamarckian":
            swarm.x = refined.clone()
        swarm.tell(f)
        if s.mode != "multistart":
            swarm.step()
        history.append({"iteration": it, "best_fitness": best.f, "mean_fitness": float(f.mean()),
                        "min_fitness": float(f.min()), "max_fitness": float(f.max()), "std_fitness": float(f.std())
                        if s.particles > 1 else 0.0})  # fmt: skip
        log.debug("%s iteration %d: best fitness %.4g", name, it, best.f)


def _epoch(problem: Problem, models: StackedModules, opt: Adam) -> float:
    total, count = 0.0, 0
    for batch in problem.batches():
        opt.zero_grad()
        loss = problem.loss(models, batch)
        loss.sum().backward()
        opt.step()
        with torch.no_grad():
            problem.project(models.params)
        total += float(loss.detach().mean())
        count += 1
    return total / max(count, 1)


def _converge(
    problem: Problem, model: nn.Module, fit: float, s: RLOSettings, epoch_losses: list[float]
) -> tuple[nn.Module, float, bool]:
    """Local convergence of the winner: full-batch L-BFGS-B inside `Problem.bounds` (or Adam epochs, its rate
    decaying to `lr * final_lr_ratio`), the fitness checked after each of up to 20 chunks; keeps the parameters
    of the best fitness seen, and whether Ctrl-C cut it short."""
    one = StackedModules([model])
    best_f, best_x = fit, one.flat()[0].clone()

    def check() -> None:
        nonlocal best_f, best_x
        with torch.no_grad():
            f = float(fitness(problem.mae(one, "train"), problem.mae(one, "val"), s.rho)[0])
        if math.isfinite(f) and f > best_f:
            best_f, best_x = f, one.flat()[0].clone()

    try:
        _refine(problem, one, s, epoch_losses, check)
    except KeyboardInterrupt:
        return one.module(best_x), best_f, True
    return one.module(best_x), best_f, False


def _refine(problem: Problem, one: StackedModules, s: RLOSettings, epoch_losses: list[float],
            check: Callable[[], None]) -> None:  # fmt: skip
    """`_converge`'s optimiser on the one model `one`, `check()` after each chunk."""
    chunks = max(1, min(20, s.final_epochs))
    per_chunk = max(1, s.final_epochs // chunks)
    if s.final_optimizer == "lbfgs":
        full = list(problem.full_batches())

        def loss() -> torch.Tensor:
            return sum(problem.loss(one, b).sum() * w for b, w in full)

        def chunk_done(value: float) -> None:
            epoch_losses.append(value)
            check()

        bounds = problem.bounds()
        lbfgs_b(list(one.params.values()), loss, chunks * per_chunk, LBFGS_HISTORY,
                [bounds.get(k) for k in one.params], per_chunk, chunk_done)  # fmt: skip
    else:
        opt = Adam(one.params.values(), lr=s.lr)
        decay = s.final_lr_ratio ** (1.0 / s.final_epochs)
        for _ in range(chunks):
            for _ in range(per_chunk):
                epoch_losses.append(_epoch(problem, one, opt))
                opt.lr *= decay
            check()
