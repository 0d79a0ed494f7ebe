"""Validation statistics of identified models: NRMSE / fit, the validation report of a record (with the correlation
tests of Billings & Voon, `correlation`), blocked cross-validation folds, divergence and extrapolation checks.

The correlation tests themselves are in `correlation`.
"""

from __future__ import annotations

import itertools
import logging
import math
from typing import Any

import numpy as np

from .correlation import DEFAULT_MAX_LAG, correlation_tests

__all__ = [
    "blocked_folds",
    "divergence",
    "extrapolation",
    "fit_percent",
    "nrmse",
    "record_range",
    "report_to_json",
    "validation_report",
]

log = logging.getLogger(__name__)


def _pair(y: np.ndarray, yhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y, dtype=np.float64).ravel()
    yhat = np.asarray(yhat, dtype=np.float64).ravel()
    if y.size != yhat.size or y.size < 2:
        raise ValueError(f"y and yhat must have the same length >= 2 (got {y.size} and {yhat.size})")
    return y, yhat


def nrmse(y: np.ndarray, yhat: np.ndarray) -> float:
    """Normalised RMSE: `RMSE(y - yhat) / std(y)` (population std), 0 for a perfect model, 1 for `yhat = mean(y)`.

    This equals `||y - yhat|| / ||y - mean(y)||`, the quantity in MATLAB `compare`'s NRMSE fit and
    SysIdentPy's `root_relative_squared_error`.
    """
    y, yhat = _pair(y, yhat)
    spread = float(np.std(y))
    if spread == 0.0:
        raise ValueError("y is constant: the NRMSE is undefined")
    return float(np.sqrt(np.mean((y - yhat) ** 2)) / spread)


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """Fit in percent, `100 (1 - NRMSE)`: 100 for a perfect model, 0 for the mean (MATLAB `compare`'s NRMSE fit)."""
    return 100.0 * (1.0 - nrmse(y, yhat))


def blocked_folds(n: int, folds: int) -> list[dict[str, Any]]:
    """Blocked cross-validation of a record of `n` samples: `folds` contiguous blocks; fold `i` tests on
    block `i`, validates on the block before it (cyclically) and trains on the others, in time order.

    Returns one `{"train": [slice, ...], "val": slice, "test": slice}` per fold. With five folds each
    fold is a 60 / 20 / 20 split; blocks are kept apart, so that no regressor spans a cut.
    """
    if isinstance(folds, bool) or int(folds) != folds or folds < 3:
        raise ValueError(f"folds must be an integer >= 3 (train, validation and test blocks; got {folds!r})")
    if isinstance(n, bool) or int(n) != n or n < folds:
        raise ValueError(f"{n!r} samples cannot be cut into {folds} blocks")
    edges = np.arange(int(folds) + 1) * (int(n) // int(folds))
    edges[-1] = int(n)  # the last block takes the remainder
    blocks = [slice(int(a), int(b)) for a, b in itertools.pairwise(edges)]
    return [{"train": [b for j, b in enumerate(blocks) if j not in (i, (i - 1) % folds)],
             "val": blocks[(i - 1) % folds], "test": blocks[i]} for i in range(int(folds))]  # fmt: skip


def validation_report(
    u: np.ndarray,
    y: np.ndarray,
    yhat_free: np.ndarray,
    yhat_one_step: np.ndarray,
    max_lag: int = DEFAULT_MAX_LAG,
    residuals: str = "one_step",
) -> dict[str, Any]:
    """Validation statistics of a model on one record.

    Args:
        u, y: the measured input and output.
        yhat_free: the free-run (simulation) prediction: the model fed its own past outputs.
        yhat_one_step: the one-step-ahead prediction: the model fed the measured past outputs.
        max_lag: the largest lag of the correlation tests.
        residuals: which errors the correlation tests take: `one_step` (`y - yhat_one_step`) or `free_run`
            (`y - yhat_free`), the prediction errors of an output-error model.

    All four arrays are aligned sample by sample and have the same length; the caller drops the
    samples that only serve as initial conditions (the first `max_lag` of the model) beforehand.
    A free run that diverged (inf or NaN in `yhat_free`) gives a non-finite `free_run_nrmse`.

    Returns:
        `free_run_nrmse`, `one_step_nrmse`, `fit_percent` (of the free run), `one_step_fit_percent`,
        `n_samples`, `residuals`, and `correlation`: `correlation_tests` on those residuals. The one-step
        residuals are the standard choice for an equation-error (NARX / NARMAX) model: they estimate its
        noise sequence, which a valid model leaves white and unrelated to the input, while its free-run
        errors are coloured by the model's own dynamics even when the model is right. An output-error
        model predicts by simulation, so its free-run errors are its noise estimate.
    """
    if residuals not in ("one_step", "free_run"):
        raise ValueError(f"residuals must be 'one_step' or 'free_run' (got {residuals!r})")
    u = np.asarray(u, dtype=np.float64).ravel()
    y, yhat_free = _pair(y, yhat_free)
    _, yhat_one_step = _pair(y, yhat_one_step)
    if u.size != y.size:
        raise ValueError(f"u and y must have the same length (got {u.size} and {y.size})")
    free = nrmse(y, yhat_free)
    one = nrmse(y, yhat_one_step)
    return {
        "free_run_nrmse": free,
        "one_step_nrmse": one,
        "fit_percent": 100.0 * (1.0 - free),
        "one_step_fit_percent": 100.0 * (1.0 - one),
        "n_samples": int(y.size),
        "residuals": residuals,
        "correlation": correlation_tests(u, y - (yhat_free if residuals == "free_run" else yhat_one_step), max_lag),
    }


def divergence(yhat: np.ndarray, bound: tuple[float, float]) -> dict[str, Any] | None:
    """Where a free run first leaves `bound` (`(lo, hi)`) or stops being finite: `{"sample", "value", "bound"}`
    (the sample counted from the first scored one; the value null where it is not finite); None if it stays.
    One warning line where it leaves."""
    y = np.asarray(yhat, dtype=np.float64).ravel()
    lo, hi = float(bound[0]), float(bound[1])
    with np.errstate(invalid="ignore"):
        out = ~(np.isfinite(y) & (y >= lo) & (y <= hi))
    if not out.any():
        return None
    i = int(np.argmax(out))
    value = float(y[i]) if math.isfinite(y[i]) else None
    log.warning("the free run left the bound [%.4g, %.4g] at sample %d (value %s): the model diverges on this record",
                lo, hi, i, "not finite" if value is None else f"{value:.4g}")  # fmt: skip
    return {"sample": i, "value": value, "bound": [lo, hi]}


def record_range(u: np.ndarray, y: np.ndarray) -> dict[str, list[float] | float]:
    """The amplitude ranges of a record's input and output and their largest rates `|first difference|`:
    what a model identified on it has seen (`extrapolation`)."""
    u, y = np.asarray(u, dtype=np.float64).ravel(), np.asarray(y, dtype=np.float64).ravel()
    return {"u": [float(u.min()), float(u.max())], "y": [float(y.min()), float(y.max())],
            "du_max": float(np.abs(np.diff(u)).max(initial=0.0)),
            "dy_max": float(np.abs(np.diff(y)).max(initial=0.0))}  # fmt: skip


def extrapolation(u: np.ndarray, y: np.ndarray, seen: dict[str, Any]) -> dict[str, float]:
    """The fraction of the samples of a record (`u`, `y`) outside the ranges a model was identified on (`seen`,
    a `record_range`): amplitude of `u` and `y`, rate `|first difference|` of each. One warning line naming
    those with any sample outside; the fractions by name (`u`, `y`, `du`, `dy`)."""
    u, y = np.asarray(u, dtype=np.float64).ravel(), np.asarray(y, dtype=np.float64).ravel()
    frac = {"u": float(np.mean((u < seen["u"][0]) | (u > seen["u"][1]))),
            "y": float(np.mean((y < seen["y"][0]) | (y > seen["y"][1]))),
            "du": float(np.mean(np.abs(np.diff(u)) > seen["du_max"])) if u.size > 1 else 0.0,
            "dy": float(np.mean(np.abs(np.diff(y)) > seen["dy_max"])) if y.size > 1 else 0.0}  # fmt: skip
    words = {"u": f"u outside [{seen['u'][0]:.4g}, {seen['u'][1]:.4g}]",
             "y": f"y outside [{seen['y'][0]:.4g}, {seen['y'][1]:.4g}]",
             "du": f"|du| above {seen['du_max']:.4g}", "dy": f"|dy| above {seen['dy_max']:.4g}"}  # fmt: skip
    outside = [f"{words[k]} on {100 * v:.1f} %" for k, v in frac.items() if v > 0]
    if outside:
        log.warning("the record leaves the identification record's range (the model extrapolates): %s of the "
                    "samples", ", ".join(outside))  # fmt: skip
    return frac


def report_to_json(report: dict[str, Any]) -> dict[str, Any]:
    """A copy of a `validation_report` or `correlation_tests` result with arrays as lists (for `json.dump`)."""

    def convert(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: convert(v) for k, v in value.items()}
        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
        return value

    return convert(report)
