"""Step 3 of the offline stage: the inverse controller (29) by RLO, `direct` on the exchanged pairs or
`specialized` through the frozen plant model, and its structure check, retried from new seeds and, where no
attempt passes, trained the other way (`controller.fallback`)."""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from .. import build, data, rlo
from ..models import FuzzyController, PlantModel
from ..models.kinds import kind_of
from .evaluation import inverse_structure
from .identification import IdentificationData, split_parts, tensors
from .loop import LoopCheck
from .problems import DirectInverseProblem, InverseProblem, SpecializedInverseProblem, Standardization
from .settings import OfflineSettings

log = logging.getLogger(__name__)


@dataclass
class ControllerFit:
    """Step 3's outcome: the kept RLO run, its structure check, every attempt's, the training that gave it, and its
    fit on the test part (the sample indices, the inverse's targets and the controller's outputs)."""

    result: rlo.RLOResult
    structure: dict[str, Any]
    attempts: list[dict[str, Any]]
    training: str
    k_test: np.ndarray
    u_test: np.ndarray
    u_fit: np.ndarray

    @property
    def model(self) -> FuzzyController:
        return self.result.model

    def public(self) -> dict[str, Any]:
        """The metrics that go into metrics.json (beside the plant model's)."""
        return {"controller_training": self.training,
                "controller_fit_rmse": float(np.sqrt(np.mean((self.u_fit - self.u_test) ** 2))),
                "controller_structure": self.structure, "controller_attempts": self.attempts,
                "controller_fit_s": sum(a["fit_s"] for a in self.attempts), "controller_fitness": self.result.fitness,
                "controller_pso_history": self.result.history}  # fmt: skip


def fit_controller(s: OfflineSettings, d: IdentificationData, model: PlantModel, ctrl_rlo: rlo.RLOSettings, Ts: float,
                   interrupted: Callable[[rlo.RLOResult], None]) -> ControllerFit:  # fmt: skip
    """Step 3: the problem of `controller.training` (`inverse_problem`), the loop check where
    `controller.max_loop_radius` is set, the controller trained with its retries (`train_controller`); where none
    passes the structure check, trained by `controller.fallback`, kept if that passes. `interrupted` saves what was
    trained on Ctrl-C."""
    c = s.controller
    problem, (D_test, u_test, k_ctrl), (X_loop, D_loop) = inverse_problem(s, d, model)
    loop = None if c.max_loop_radius is None else LoopCheck(X_loop, D_loop, Ts, c.max_loop_radius)
    res_c, structure, attempts = train_controller(problem, ctrl_rlo, c.retries, s.progress, model, D_test,
                                                  d.Xs["test"], interrupted, loop)  # fmt: skip
    attempts, training = [a | {"training": c.training} for a in attempts], c.training
    if not structure["accepted"] and c.fallback not in (None, c.training):
        log.warning("controller: no %s training passed the structure check; training it %s "
                    "(offline.controller.fallback)", c.training, c.fallback)  # fmt: skip
        problem = inverse_problem(s, d, model, c.fallback)[0]
        res_f, structure_f, more = train_controller(problem, ctrl_rlo, c.retries, s.progress, model, D_test,
                                                    d.Xs["test"], interrupted, loop)  # fmt: skip
        attempts += [a | {"training": c.fallback} for a in more]
        if structure_f["accepted"]:  # else the nearest of the first method stays
            res_c, structure, training = res_f, structure_f, c.fallback
    for p in model.parameters():
        p.requires_grad_(True)
    with torch.no_grad():
        u_fit = res_c.model(D_test).double().numpy()
    return ControllerFit(res_c, structure, attempts, training, k_ctrl, u_test, u_fit)


def inverse_problem(s: OfflineSettings, d: IdentificationData, model: PlantModel,
                    training: str | None = None,
                    ) -> tuple[rlo.Problem, Any, tuple[torch.Tensor, torch.Tensor]]:  # fmt: skip
    """Step 3 as an RLO problem (by `training`, default `controller.training`); also the test part's data
    vectors, targets and sample indices; and the test part's model regressors and data vectors on the same
    rows (`loop.LoopCheck`)."""
    c, S_u, S_y = s.controller, s.model.S_u, s.model.S_y
    training = training or c.training

    def new_ctrl(generator: torch.Generator | None = None) -> FuzzyController:
        return build.fuzzy_controller(c, S_u, S_y, s.u_bounds, generator)

    h_bounds = (s.u_bounds[0] * S_u, s.u_bounds[1] * S_u)  # the consequents' range (u = h / S_u)
    D, Uk, kd = data.inverse_pairs(d.u, d.y, c.p, c.q, S_u, S_y)
    dparts = split_parts(len(kd), s.data.split)
    scaling = Standardization(D[dparts["train"]]) if c.standardize else None
    Dn = D if scaling is None else scaling.apply(D)  # what RLO trains on
    Ds, Us = tensors({p: Dn[sl] for p, sl in dparts.items()}), tensors({p: Uk[sl] for p, sl in dparts.items()})
    # the controller's data vectors aligned with the model's regressors on the same k
    k_common = np.intersect1d(d.k, kd)
    rows = np.searchsorted(kd, k_common)
    Xc, Yc = d.X[np.searchsorted(d.k, k_common)], d.y[k_common]
    cparts = split_parts(len(k_common), s.data.split)
    Dt, Xt, Yt = (tensors({p: A[sl] for p, sl in cparts.items()}) for A in (Dn[rows], Xc, Yc))
    if training == "direct":
        loader = data.make_loader(Dn[dparts["train"]], Uk[dparts["train"]], s.data.batch_size, s.seed)
        problem: InverseProblem = DirectInverseProblem(new_ctrl, h_bounds, Ds, Us, loader)
    else:
        problem = SpecializedInverseProblem(new_ctrl, h_bounds, model, kind_of(s.model.kind), Dt, Xt, Yt,
                                            s.data.batch_size, s.seed)  # fmt: skip
    problem.standardization = scaling
    # the checks read the trained controller (`InverseProblem.finish`) on the unscaled vectors
    D_test, D_loop = (torch.as_tensor(A, dtype=torch.float32) for A in (D[dparts["test"]], D[rows][cparts["test"]]))
    return problem, (D_test, Uk[dparts["test"]], kd[dparts["test"]]), (Xt["test"], D_loop)


def train_controller(problem: rlo.Problem, ctrl_rlo: rlo.RLOSettings, retries: int, progress: bool, model: nn.Module,
                     D_test: torch.Tensor, X_test: torch.Tensor, interrupted: Callable[[rlo.RLOResult], None],
                     loop: LoopCheck | None = None,
                     ) -> tuple[rlo.RLOResult, dict[str, Any], list[dict[str, Any]]]:  # fmt: skip
    """Step 3: the inverse controller by RLO and its structure check (`inverse_structure`, on the test part);
    while the check fails, again from a seed derived from the configured one and the attempt, at most `retries`
    times. The first accepted controller is kept, else the nearest to accepted; also every attempt's check."""
    attempts: list[dict[str, Any]] = []
    kept: tuple[rlo.RLOResult, dict[str, Any]] | None = None
    for attempt in range(retries + 1):
        seed = (
            ctrl_rlo.seed
            if attempt == 0
            else int(np.random.SeedSequence([ctrl_rlo.seed, attempt]).generate_state(1)[0])
        )
        log.info("controller: RLO with %d particles x %d iterations (seed %d)", ctrl_rlo.particles,
                 ctrl_rlo.iterations, seed)  # fmt: skip
        res = rlo.train(problem, dataclasses.replace(ctrl_rlo, seed=seed), progress, "controller")
        if res.interrupted:
            interrupted(res)
        structure = inverse_structure(res.model, model, D_test, X_test, loop) | {"seed": seed}
        attempts.append(structure | {"fit_s": res.fit_s})
        accepted = structure["accepted"]
        log.info("controller: S = %.3f, du/dy = %.4g /V, 1/b0 = %.4g /V%s -> %s", structure["sum_past_u_sensitivity"],
                 structure["du_dy"], 1 / structure["b0"], _loop_text(structure),
                 "accepted" if accepted else "NOT accepted")  # fmt: skip
        if kept is None or _rejection(structure, loop) < _rejection(kept[1], loop):
            kept = res, structure
        if accepted:
            break
        if attempt < retries:
            log.warning("controller: the structure check failed (b0 du/dy = %.3g, S = %.3g%s); training it again "
                        "from another seed (%d of offline.controller.retries = %d)", structure["inverse_gain_ratio"],
                        structure["sum_past_u_sensitivity"], _loop_text(structure), attempt + 1, retries)  # fmt: skip
    assert kept is not None
    return kept[0], kept[1], attempts


def _rejection(structure: dict[str, Any], loop: LoopCheck | None) -> tuple[bool, float, float, float]:
    """How far a controller is from accepted (smaller is nearer): `S >= 1` first, then how far `b0 du/dy`
    lies outside [0.5, 2], then how far the loop's radius lies beyond its bound, then `|log(b0 du/dy)|`.
    (Without a loop failure the order is the medians' alone, as before the loop check.)"""
    ratio, radius = structure["inverse_gain_ratio"], structure["loop_radius"]
    off = abs(math.log(ratio)) if ratio > 0 else math.inf
    beyond = max(0.0, radius - loop.max_radius) if loop is not None and radius is not None else 0.0
    return structure["sum_past_u_sensitivity"] >= 1.0, max(0.0, off - math.log(2.0)), beyond, off


def _loop_text(structure: dict[str, Any]) -> str:
    radius = structure["loop_radius"]
    return "" if radius is None else f", loop radius = {radius:.3f}"
