"""The offline stage's trainable models: the NARMAX plant model (network or polynomial) and the fuzzy controller.

Every plant model is a `PlantModel`; what the stages need of each kind of them is `models.kinds`."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np
import torch

from .fuzzy import FuzzyController
from .narx import NarxPlant
from .polynomial import PolyNarx

__all__ = ["FuzzyController", "NarxPlant", "PlantModel", "PolyNarx", "one_step", "residuals"]


class PlantModel(Protocol):
    """A one-step predictor `yhat_k = P(x_k)` (28) on the scaled regressor of `u_lags` then `y_lags`, a torch
    module: `kind` names its entry in `models.kinds`."""

    kind: str
    u_lags: tuple[int, ...]
    y_lags: tuple[int, ...]
    S_u: float
    S_y: float
    output_error: bool  # its prediction errors are its free-run residuals (`residuals`)

    @property
    def max_lag(self) -> int: ...

    def __call__(self, x: torch.Tensor) -> torch.Tensor: ...

    def parameters(self, recurse: bool = True) -> Iterator[torch.nn.Parameter]: ...

    def structure(self) -> dict[str, Any]: ...

    def one_step(self, X: np.ndarray, y: np.ndarray) -> np.ndarray: ...

    def free_run(self, u: np.ndarray, y_init: np.ndarray) -> np.ndarray: ...


def one_step(model: PlantModel, X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """One-step predictions (28) on the rows `X` of one contiguous run (`y`: the measured outputs on
    them, which a model with noise terms needs for its residuals); float64."""
    return model.one_step(np.asarray(X, dtype=float), y)


def residuals(model: PlantModel) -> str:
    """Which errors are the model's prediction errors, for `validation.validation_report`: `free_run` for an
    output-error model (`PolyNarx.output_error`), `one_step` otherwise."""
    return "free_run" if model.output_error else "one_step"
