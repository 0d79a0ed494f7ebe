"""The plant-model kinds, chosen by name (`model.kind`) in this one place.

A kind is what every stage needs of one plant-model class, behind one protocol (`PlantKind`): the
regressors Step 1 builds (`lags`), its structure checks (`check`), its fit (`fit`, Step 2), what its
checkpoint must match (`expected_structure`, `from_structure`), its closed-form Jacobians for the online
loop (`jacobian`), its terms in the exported C step (`c_terms`), and how the specialised inverse training
predicts with the controller's input in place of `u_k` (`inverse_rows`, `with_input`). The model classes
stay plain torch modules; a model names its kind (`model.kind`). `register` adds a kind (a plug-in's).
The configuration's side of a kind, the `model.*` keys it reads, is `config.offline_checks.MODEL_KIND_KEYS`.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from .. import build, data, limits, rlo
from ..artifacts import CheckpointError
from ..checkpoint import DEFAULT_KIND
from ..config import ConfigError
from ..offline import crossval, structure
from ..offline.problems import narx_problem
from ..online.jacobians import NarxJacobian, PolyJacobian
from . import PlantModel
from .narx import NarxPlant
from .polynomial import PolyNarx, polyval

log = logging.getLogger(__name__)

#: the kind of a checkpoint's structure that names none (the network's, `NarxPlant.structure`)


@dataclass
class Fit:
    """Step 2's outcome: the model, the identification data on its own regressors, the time it took, the
    swarm's run where one trained it (`rlo.RLOResult`: fitness, history, interrupted), and its selection
    report where it chose its own terms."""

    model: PlantModel
    data: Any  # offline.identification.IdentificationData
    fit_s: float
    rlo: rlo.RLOResult | None = None
    selection: dict[str, Any] | None = None

    @property
    def fitness(self) -> float | None:
        """The swarm's best fitness (None: no swarm trained the model)."""
        return None if self.rlo is None else self.rlo.fitness

    @property
    def history(self) -> list[dict[str, float]]:
        """The swarm's per-iteration record (empty: no swarm)."""
        return [] if self.rlo is None else self.rlo.history


@dataclass(frozen=True)
class CTerms:
    """What the exported C step (`export_c`) needs of a plant model beyond its lags and flat parameters: the
    hidden width (`NC_NH`), the factors per term (`NC_ND`), whether it is the polynomial (`NC_POLY`), and
    extra constant lines of the weights header."""

    hidden: int
    factors: int
    poly: bool
    weights: list[str] = field(default_factory=list)


class PlantKind:
    """One kind of plant model: what the offline stage, the checkpoints, the online loop and the C export
    need of it. Subclasses set `name` and `model_class` and override what differs."""

    name: str
    model_class: type[nn.Module]

    def lags(self, c: Any) -> data.Lags:
        """The regressors Step 1 builds from the model configuration `c` (`config.ModelCfg`)."""
        return data.Lags(tuple(c.u_lags), tuple(c.y_lags))

    def check(self, c: Any) -> None:
        """Structure errors of `c` before any simulation (a `ConfigError`)."""

    def fit(self, s: Any, d: Any, model_rlo: rlo.RLOSettings) -> Fit:
        """Step 2 on `d` (`IdentificationData`) under the offline settings `s` (`OfflineSettings`)."""
        raise NotImplementedError

    def expected_structure(self, c: Any) -> dict[str, Any]:
        """What a stored model's structure must match to serve the configuration `c`."""
        return {"kind": self.name}

    def from_structure(self, structure: dict[str, Any]) -> PlantModel:
        """The (untrained) model a checkpoint's structure, less `kind`, describes."""
        return self.model_class(**structure)

    def jacobian(self, model: PlantModel) -> Any:
        """The closed-form evaluator the online loop steps (as `online.jacobians.NarxJacobian`): `u_lags`,
        `y_lags`, `S_u`, `S_y`, the flat parameters `theta` (updated in place), `__call__(x)`, `grads(x)`
        (value, input and parameter derivatives) and `value_and_gain(x, col)`."""
        raise ValueError(f"the online loop has no closed-form Jacobians of a {self.name} model")

    def c_terms(self, model: PlantModel) -> CTerms:
        """The model's part of the exported C step."""
        raise ValueError(f"the C export has no {self.name} model")

    def inverse_rows(self, model: PlantModel, x: torch.Tensor) -> torch.Tensor:
        """What `with_input` needs of each row of regressors `x` (default: the rows themselves)."""
        return x

    def with_input(self, model: PlantModel, rows: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """`(H, B)` predictions on `rows` with the scaled input `u` (`(H, B)`) in place of `S_u u_k`."""
        x = rows.expand(u.shape[0], *rows.shape).clone()
        x[..., model.u_lags.index(0)] = u
        return model(x)


class NetworkKind(PlantKind):
    """`NarxPlant` (28): the MLP trained by RLO."""

    name, model_class = "network", NarxPlant

    def fit(self, s: Any, d: Any, model_rlo: rlo.RLOSettings) -> Fit:
        """By RLO (PSO seeding, back-propagation); an interrupted run's best so far (`fit.rlo.interrupted`)."""
        # the largest arrays RLO allocates: every particle's hidden drive over the validation free run (float64),
        # and the full-batch activations and their gradients of the final L-BFGS (float32)
        n_val, n_train = d.parts["val"].stop - d.parts["val"].start, d.parts["train"].stop - d.parts["train"].start
        need = max(8.0 * n_val * model_rlo.particles * s.model.hidden, 3 * 4.0 * n_train * s.model.hidden)
        what = f"offline.model.hidden = {s.model.hidden} with {model_rlo.particles} particles on {n_train + n_val} rows"
        limits.check_memory(need, what, "training arrays", "Lower offline.model.hidden or offline.model.rlo.particles")
        log.info("plant model: RLO with %d particles x %d iterations", model_rlo.particles, model_rlo.iterations)
        res = rlo.train(narx_problem(s, d), model_rlo, s.progress, "plant model")
        return Fit(res.model, d, res.fit_s, rlo=res)

    def expected_structure(self, c: Any) -> dict[str, Any]:
        return {"kind": self.name, **build.narx_model(c).structure()}

    def jacobian(self, model: PlantModel) -> NarxJacobian:
        return NarxJacobian(model)

    def c_terms(self, model: PlantModel) -> CTerms:
        return CTerms(model.hidden.out_features, 1, False)


def _row(values: np.ndarray) -> str:
    return "{" + ", ".join(str(int(v)) for v in values) + "}"


class PolynomialKind(PlantKind):
    """`PolyNarx`: terms chosen by forward selection, coefficients by (extended) least squares (`structure`)."""

    name, model_class = "polynomial", PolyNarx

    def lags(self, c: Any) -> data.Lags:
        """Every candidate lag of the search."""
        return data.Lags(tuple(range(c.poly.max_u_lag + 1)), tuple(range(1, c.poly.max_y_lag + 1)))

    def fit(self, s: Any, d: Any, model_rlo: rlo.RLOSettings) -> Fit:
        """By forward selection (`model.poly.selection`: on the validation part or cross-validated); the data
        narrowed to the regressors of the lags it kept. No swarm."""
        t0 = time.perf_counter()
        n_cand = structure.n_candidates(d.X.shape[1], s.model.poly.degree)
        limits.check_memory(3 * 8.0 * (d.parts["train"].stop - d.parts["train"].start) * n_cand,
                            f"offline.model.poly with {n_cand} candidate terms", "candidate matrices",
                            "Lower offline.model.poly.degree, max_u_lag or max_y_lag")  # fmt: skip
        select = crossval.select if s.model.poly.selection == "cv" else structure.select
        try:
            with np.errstate(all="ignore"):  # a diverging candidate's free run saturates; the selection reports it
                model, report, cols = select(d.X, d.Y, d.k, d.parts, d.u, d.y, d.lags, s.model.poly, s.model.S_u,
                                             s.model.S_y)  # fmt: skip
        except ValueError as exc:
            raise ConfigError(f"offline.model.{exc}") from exc
        X = d.X[:, cols]
        Xs = {p: torch.as_tensor(X[sl], dtype=torch.float32) for p, sl in d.parts.items()}
        d = dataclasses.replace(d, lags=data.Lags(model.u_lags, model.y_lags), X=X, Xs=Xs)
        return Fit(model, d, time.perf_counter() - t0, selection=report)

    def jacobian(self, model: PlantModel) -> PolyJacobian:
        return PolyJacobian(model)

    def c_terms(self, model: PlantModel) -> CTerms:
        terms = f"static const int TERMS[NC_NP][NC_ND] = {{{', '.join(_row(r) for r in model.index)}}};"
        return CTerms(1, model.index.shape[1], True, [terms])

    @torch.no_grad()
    def inverse_rows(self, model: PlantModel, x: torch.Tensor) -> torch.Tensor:
        """The coefficients of the prediction as a polynomial in `S_u u_k` (`PolyNarx.in_column`)."""
        return model.in_column(x.double(), model.u_lags.index(0)).to(x.dtype)

    def with_input(self, model: PlantModel, rows: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return polyval(rows, u)


#: the kinds by name, in the order `model.kind`'s error message lists them
KINDS: dict[str, PlantKind] = {k.name: k for k in (PolynomialKind(), NetworkKind())}


def register(kind: PlantKind) -> PlantKind:
    """Add (or replace) a kind under its name; returns it."""
    KINDS[kind.name] = kind
    return kind


def kind_of(name: str) -> PlantKind:
    """The kind named `name` (a `ConfigError` naming the kinds otherwise)."""
    if name not in KINDS:
        raise ConfigError(f"offline.model.kind must be one of {tuple(KINDS)} (got {name!r})")
    return KINDS[name]


def is_model(obj: Any) -> bool:
    """Whether `obj` is a built plant model of a registered kind."""
    return isinstance(obj, nn.Module) and getattr(obj, "kind", None) in KINDS


def model_kind(model: PlantModel) -> PlantKind:
    """The kind of a built model (`model.kind`)."""
    return kind_of(model.kind)


def from_structure(structure: dict[str, Any]) -> PlantModel:
    """The plant model a checkpoint's `structure` describes (no `kind`: `DEFAULT_KIND`)."""
    s = dict(structure)
    name = s.pop("kind", DEFAULT_KIND)
    if name not in KINDS:
        raise ValueError(f"unknown plant model kind {name!r}")
    return KINDS[name].from_structure(s)


def rebuild(ck: dict, where: str = "the checkpoint") -> nn.Module:
    """The plant model a checkpoint's recorded structure describes (of its kind), not yet loaded."""
    try:
        return from_structure(ck["structure"])
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{where}: its recorded structure is unusable ({exc})") from exc


__all__ = ["KINDS", "CTerms", "Fit", "NetworkKind", "PlantKind", "PolynomialKind", "from_structure",
           "is_model", "kind_of", "model_kind", "rebuild", "register"]  # fmt: skip
