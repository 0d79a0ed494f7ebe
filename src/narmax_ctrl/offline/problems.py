"""The offline stage's three training problems for RLO: the plant model (28) and the inverse controller (29)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .. import build, data, rlo
from ..config import ModelCfg
from ..models import FuzzyController, PlantModel
from ..models.narx import free_run_stacked
from .evaluation import segments


def _seeded(make, generator: torch.Generator) -> nn.Module:
    torch.manual_seed(int(torch.randint(0, 2**31 - 1, (1,), generator=generator)))
    return make()


class NarxProblem(rlo.Problem):
    """Series-parallel fit of eq. (28): MSE in scaled units, errors in volts.

    `Xi_1` is the one-step MAE on the training part; `Xi_2` on the validation
    part is the free-run (30) MAE when `val_free_run` (the model runs
    recurrently online, so that is the error that matters; a model can be good
    one step ahead and unstable in parallel), else one-step.
    """

    def __init__(self, model_cfg: ModelCfg, X: dict[str, torch.Tensor], Y: dict[str, torch.Tensor], loader,
                 val_runs: list[tuple[np.ndarray, np.ndarray]] | None = None) -> None:  # fmt: skip
        self.cfg, self.X, self.Y, self.loader = model_cfg, X, Y, loader  # cfg: scalers resolved
        #: (u, y) of each contiguous segment of the validation part, with max_lag leading samples
        self.val_runs = val_runs

    def make(self, generator: torch.Generator) -> nn.Module:
        return _seeded(lambda: build.narx_model(self.cfg), generator)

    def batches(self):
        return self.loader

    def full_batches(self):
        return [((self.X["train"], self.Y["train"]), 1.0)]

    def loss(self, models: rlo.StackedModules, batch) -> torch.Tensor:
        x, y = batch
        return ((models(x) - y) * self.cfg.S_y).pow(2).mean(-1)

    def mae(self, models: rlo.StackedModules, part: str) -> torch.Tensor:
        if part == "val" and self.val_runs:
            c, errors = self.cfg, []
            for u, y in self.val_runs:
                yhat = free_run_stacked(models.params, u, y, c.u_lags, c.y_lags, c.S_u, c.S_y, c.activation)
                errors.append(np.abs(yhat - y[len(y) - yhat.shape[1] :]))
            return torch.as_tensor(np.concatenate(errors, axis=1).mean(-1))
        return (models(self.X[part]) - self.Y[part]).abs().mean(-1)


def narx_problem(s, d) -> NarxProblem:
    """The network's Step 2 as an RLO problem on `d` (`IdentificationData`) under `s` (`OfflineSettings`):
    shuffled training pairs, validation free run."""
    loader = data.make_loader(d.X[d.parts["train"]], d.Y[d.parts["train"]], s.data.batch_size, s.seed)
    runs = [(d.u[a:b], d.y[a:b]) for a, b in segments(d.k[d.parts["val"]], d.lags.max_lag)]
    return NarxProblem(s.model, d.Xs, d.Ys, loader, runs if s.model.val_free_run else None)


#: an entry of the data vectors whose spread is below this share of its size (at least 1) is constant
CONSTANT_SPREAD = 1e-9


class Standardization:
    """The controller's data vectors centred and scaled to unit spread, entry by entry, with the training part's
    mean and standard deviation (`controller.standardize`). RLO trains on them; `fold` then moves the scaling
    into (7)'s `C` and the rules' centres, which gives the same controller on the unscaled vectors (the
    projections `z` themselves are unchanged). On an oversampled plant the data vector's entries move almost
    together, and the one-step inverse lies along their small differences; scaled, it is within reach of
    training from the usual random `C`."""

    def __init__(self, D_train: np.ndarray) -> None:
        self.mean = D_train.mean(0)
        std = D_train.std(0)
        constant = std <= CONSTANT_SPREAD * np.maximum(np.abs(self.mean), 1.0)  # its spread is rounding
        self.std = np.where(constant, 1.0, std)  # a constant entry is left unscaled

    def apply(self, D: np.ndarray) -> np.ndarray:
        return (D - self.mean) / self.std

    @torch.no_grad()
    def fold(self, ctrl: FuzzyController) -> FuzzyController:
        """`C_s (d - m) / s = C d - C m` with `C = C_s / s`: `C` takes the scale, the centres the shift."""
        C = ctrl.C / torch.as_tensor(self.std, dtype=ctrl.C.dtype)
        ctrl.centers += (C @ torch.as_tensor(self.mean, dtype=C.dtype)).unsqueeze(1)
        ctrl.C.copy_(C)
        return ctrl


class InverseProblem(rlo.Problem):
    """What the controller's two fits share: `FuzzyController`s whose consequents keep to `h_bounds`, trained
    on data vectors scaled by `standardization` where one is given."""

    h_bounds: tuple[float, float]
    standardization: Standardization | None = None

    def bounds(self) -> dict[str, tuple[float, float]]:
        """The consequents within `[S_u u_L, S_u u_U]` (as `FuzzyController.project_` keeps one model's)."""
        return {"consequents": self.h_bounds}

    def finish(self, model: nn.Module) -> nn.Module:
        """The controller on unscaled data vectors."""
        return model if self.standardization is None else self.standardization.fold(model)


class DirectInverseProblem(InverseProblem):
    """The paper's inverse fit (29): `u_k` from `[y_k, ..., y_{k-p}, u_{k-1}, ..., u_{k-q}]`."""

    def __init__(self, make_ctrl, h_bounds, D: dict[str, torch.Tensor], U: dict[str, torch.Tensor], loader) -> None:
        self.make_ctrl, self.h_bounds, self.D, self.U, self.loader = make_ctrl, h_bounds, D, U, loader

    def make(self, generator: torch.Generator) -> nn.Module:
        return self.make_ctrl(generator)

    def batches(self):
        return self.loader

    def full_batches(self):
        return [((self.D["train"], self.U["train"]), 1.0)]

    def loss(self, models: rlo.StackedModules, batch) -> torch.Tensor:
        d, u = batch
        return (models(d) - u).pow(2).mean(-1)

    def mae(self, models: rlo.StackedModules, part: str) -> torch.Tensor:
        return (models(self.D[part]) - self.U[part]).abs().mean(-1)


class SpecializedInverseProblem(InverseProblem):
    """Specialised inverse learning (Psaltis et al.): train `C_F` through the frozen plant model.

    For each recorded `k`, the controller sees the training data vector
    `d_k = [y_k, ..., y_{k-p}, u_{k-1}, ..., u_{k-q}]` (6b); its output replaces
    `u_k` in the model's regressor, and the loss is the model's one-step miss
    `(S_y (P(C_F(d_k), u_{k-1}, ..., y_{k-1}, ...) - y_k))^2`. The controller
    thus learns to invert the *model*: the unmodelled part of the measured `y_k`
    (the delayed echo) does not sit in a regressor of the target `u_k`, which
    in the direct fit (29) shrinks `du/dy_k` (errors in variables). Errors in
    volts.

    The model's kind (`models.kinds.PlantKind`: `inverse_rows`, `with_input`) says what it needs of each
    row, computed once (the polynomial's coefficients in `u_k`, so a step back-propagates through the controller
    and a Horner sum instead of the model). The training rows are shuffled as `data.make_loader`'s.
    """

    def __init__(self, make_ctrl, h_bounds, model: PlantModel, kind, D: dict[str, torch.Tensor],
                 X: dict[str, torch.Tensor], Y: dict[str, torch.Tensor], batch_size: int,
                 seed: int) -> None:  # fmt: skip
        self.make_ctrl, self.h_bounds, self.model, self.kind = make_ctrl, h_bounds, model, kind
        for p in model.parameters():
            p.requires_grad_(False)
        self.rows = {p: kind.inverse_rows(model, x) for p, x in X.items()}
        self.D, self.Y = D, Y
        self.loader = data.shuffled_batches((D["train"], self.rows["train"], Y["train"]), batch_size, seed)

    def make(self, generator: torch.Generator) -> nn.Module:
        return self.make_ctrl(generator)

    def batches(self):
        return self.loader

    def full_batches(self):
        return [((self.D["train"], self.rows["train"], self.Y["train"]), 1.0)]

    def errors(self, models: rlo.StackedModules, d: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The model's misses `(H, B)` with each controller's `u_k`; `x`: rows of `self.rows`."""
        return self.kind.with_input(self.model, x, models(d) * self.model.S_u) - y

    def loss(self, models: rlo.StackedModules, batch) -> torch.Tensor:
        return (self.errors(models, *batch) * self.model.S_y).pow(2).mean(-1)

    def mae(self, models: rlo.StackedModules, part: str) -> torch.Tensor:
        return self.errors(models, self.D[part], self.rows[part], self.Y[part]).abs().mean(-1)
