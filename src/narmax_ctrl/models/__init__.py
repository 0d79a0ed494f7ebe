"""The offline stage's trainable models: the NARMAX plant model (network or polynomial) and the fuzzy controller."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .fuzzy import FuzzyController
from .narx import NarxPlant
from .polynomial import PolyNarx

PlantModel = NarxPlant | PolyNarx

__all__ = ["FuzzyController", "NarxPlant", "PlantModel", "PolyNarx", "from_structure", "one_step", "residuals"]


def from_structure(structure: dict[str, Any]) -> PlantModel:
    """The plant model a checkpoint's `structure` describes (no `kind`: the network)."""
    s = dict(structure)
    kind = s.pop("kind", "network")
    if kind == "polynomial":
        return PolyNarx(**s)
    if kind == "network":
        return NarxPlant(**s)
    raise ValueError(f"unknown plant model kind {kind!r}")


def one_step(model: PlantModel, X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """One-step predictions (28) on the rows `X` of one contiguous run (`y`: the measured outputs on
    them, which a model with noise terms needs for its residuals); float64."""
    if isinstance(model, PolyNarx):
        return model.one_step(np.asarray(X, dtype=float), y)
    with torch.no_grad():
        return model(torch.as_tensor(X, dtype=next(model.parameters()).dtype)).double().numpy()


def residuals(model: PlantModel) -> str:
    """Which errors are the model's prediction errors, for `validation.validation_report`: `free_run` for an
    output-error model (`PolyNarx.output_error`), `one_step` otherwise."""
    return "free_run" if getattr(model, "output_error", False) else "one_step"
