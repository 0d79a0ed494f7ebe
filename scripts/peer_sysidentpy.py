"""Peer comparison: SysIdentPy's FROLS polynomial NARX and a least-squares ARX on one measured record.

Both models are fitted on the first part of the record and judged on the validation and test parts:
free-run NRMSE / fit % (the model fed its own past outputs, started from the true initial lags of
the part) and one-step NRMSE / fit % (the model fed the measured past outputs).

SysIdentPy pins numpy below 2.4, so it is not a dependency of narmax-ctrl: run this script in a
separate environment with the `peer` extra (`pip install sysidentpy==0.9.0 numpy`). It needs only
numpy, SysIdentPy and the package's `records` and `validation` modules (found through the
repository's `src/` when narmax-ctrl is not installed; neither module imports torch):

    python scripts/peer_sysidentpy.py --out peer.json

`frols_and_arx(u, y, split, ylag, xlag, degree)` does the work and can be called with any record.
"""

from __future__ import annotations

import argparse
import importlib.machinery
import importlib.util
import json
import logging
import math
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _light_package() -> None:
    """Make `narmax_ctrl.records` / `.validation` importable without running the package's `__init__`
    (which imports the whole framework: torch, Hydra, ...): an empty package over the repository's
    `src/narmax_ctrl`, unless the package is importable already."""
    if importlib.util.find_spec("narmax_ctrl") is not None:
        return
    pkg = importlib.util.module_from_spec(importlib.machinery.ModuleSpec("narmax_ctrl", None, is_package=True))
    pkg.__path__ = [str(Path(__file__).resolve().parents[1] / "src" / "narmax_ctrl")]
    sys.modules["narmax_ctrl"] = pkg


_light_package()

from sysidentpy.basis_function import Polynomial  # noqa: E402  (after _light_package)
from sysidentpy.model_structure_selection import FROLS  # noqa: E402  (after _light_package)
from sysidentpy.parameter_estimation import LeastSquares  # noqa: E402  (after _light_package)
from sysidentpy.utils.display_results import results as frols_terms  # noqa: E402  (after _light_package)

from narmax_ctrl.correlation import DEFAULT_MAX_LAG, correlation_tests  # noqa: E402  (after _light_package)
from narmax_ctrl.records import RecordError, dataset_path, despike, load_records  # noqa: E402  (after _light_package)
from narmax_ctrl.validation import blocked_folds, nrmse  # noqa: E402

log = logging.getLogger("peer_sysidentpy")

DEFAULT_SPLIT = (0.6, 0.2, 0.2)
DEFAULT_LAG = 2  # ylag = xlag = 2 and degree 2: SysIdentPy's buck-converter example
DEFAULT_DEGREE = 2
DEFAULT_DATASET = "buck_id.csv"
#: FROLS settings of SysIdentPy's buck-converter example: AIC chooses the number of terms among the
#: first N_INFO_VALUES candidates ranked by the error reduction ratio; parameters by least squares.
INFO_CRITERION = "aic"
N_INFO_VALUES = 8
PARTS = ("train", "validation", "test")


def split_samples(n: int, fractions: Sequence[float] = DEFAULT_SPLIT) -> tuple[slice, slice, slice]:
    """Contiguous, time-ordered (train, validation, test) slices of `n` samples.

    The same rule as the package's `narmax_ctrl.data.split`: the train and validation lengths are
    `round(f * n)`, the test part takes the rest. The package applies it to its regressor rows
    (samples `max_lag ... n - 1`); here it is applied to the samples, and each part's first `max_lag`
    samples serve as its initial conditions, so a part's scored samples start `max_lag` later.
    """
    f = [float(x) for x in fractions]
    if len(f) != len(PARTS) or not all(x > 0 for x in f) or not math.isclose(sum(f), 1.0, abs_tol=1e-9):
        raise ValueError(f"split must be three positive fractions summing to 1 (got {list(fractions)})")
    n_train, n_val = round(f[0] * n), round(f[1] * n)
    if min(n_train, n_val, n - n_train - n_val) < 1:
        raise ValueError(f"split of {n} samples by {f} leaves an empty part")
    return slice(0, n_train), slice(n_train, n_train + n_val), slice(n_train + n_val, n)


def _scores(u: np.ndarray, y: np.ndarray, free: np.ndarray, one: np.ndarray, max_lag: int) -> dict[str, Any]:
    """NRMSE and fit % of a part, on its samples after the `max_lag` initial conditions, and the
    correlation tests of its one-step residuals (`narmax_ctrl.correlation.correlation_tests`)."""
    u, y, free, one = u[max_lag:], y[max_lag:], free[max_lag:], one[max_lag:]
    out: dict[str, Any] = {"n_scored": int(y.size)}
    for name, yhat in (("free_run", free), ("one_step", one)):
        if np.all(np.isfinite(yhat)):
            e = nrmse(y, yhat)
            out[f"{name}_nrmse"], out[f"{name}_fit_percent"] = e, 100.0 * (1.0 - e)
        else:  # a free run that diverged
            out[f"{name}_nrmse"] = out[f"{name}_fit_percent"] = None
    tests = correlation_tests(u, y - one, max_lag=min(DEFAULT_MAX_LAG, (y.size - 1) // 2))["tests"]
    out["correlation_passed"] = {key: bool(t["passed"]) for key, t in tests.items()}
    return out


def _arx_rows(u: np.ndarray, y: np.ndarray, ylag: int, xlag: int) -> np.ndarray:
    """Regressor rows `[1, y_{k-1} .. y_{k-ylag}, u_{k-1} .. u_{k-xlag}]` for k = max_lag .. n - 1."""
    m = max(ylag, xlag)
    n = y.size
    cols = [np.ones(n - m)]
    cols += [y[m - i : n - i] for i in range(1, ylag + 1)]
    cols += [u[m - i : n - i] for i in range(1, xlag + 1)]
    return np.column_stack(cols)


def _arx_free_run(theta: np.ndarray, u: np.ndarray, y0: np.ndarray, ylag: int, xlag: int) -> np.ndarray:
    """Simulate the ARX from the initial outputs `y0` (length max_lag) over the whole input `u`."""
    m = max(ylag, xlag)
    yhat = np.empty(u.size)
    yhat[:m] = y0
    a, b = theta[1 : 1 + ylag], theta[1 + ylag :]
    for k in range(m, u.size):
        yhat[k] = theta[0] + a @ yhat[k - ylag : k][::-1] + b @ u[k - xlag : k][::-1]
    return yhat


def frols_and_arx(
    u: np.ndarray,
    y: np.ndarray,
    split: Sequence[float] = DEFAULT_SPLIT,
    ylag: int = DEFAULT_LAG,
    xlag: int = DEFAULT_LAG,
    degree: int = DEFAULT_DEGREE,
    n_info_values: int = N_INFO_VALUES,
    fit_validation: bool = False,
) -> dict[str, Any]:
    """Fit SysIdentPy's FROLS (polynomial NARX) and a least-squares ARX on the train part; score all parts.

    Args:
        u, y: one record (1-D, equal length).
        split: train/validation/test fractions (see `split_samples`).
        ylag, xlag: the output and input lags (lags 1 .. ylag and 1 .. xlag, for both models).
        degree: the polynomial degree of FROLS's candidate terms.
        fit_validation: fit on the train and validation parts together (the package's `poly.selection=cv`
            chooses and fits on both); the validation part is then scored in-sample.

    Returns:
        `{"n_samples", "split": {part: [start, stop]}, "settings", "frols": {...}, "arx": {...}}`, each
        model with `terms` (FROLS: regressor, parameter, ERR; ARX: names and parameters), `fit_seconds`
        and, per part, `free_run_nrmse`, `free_run_fit_percent`, `one_step_nrmse`,
        `one_step_fit_percent` (None where a free run diverged), `n_scored` and `correlation_passed`
        (the Billings-Voon tests on the one-step residuals, max lag 20: test name -> passed).
    """
    u = np.asarray(u, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if u.size != y.size:
        raise ValueError(f"u and y must have the same length (got {u.size} and {y.size})")
    m = max(ylag, xlag)
    parts = dict(zip(PARTS, split_samples(y.size, split), strict=True))
    if min(p.stop - p.start for p in parts.values()) <= 2 * m:
        raise ValueError(f"a part of {y.size} samples split by {list(split)} is too short for lags {ylag}, {xlag}")
    train = slice(0, parts["validation"].stop) if fit_validation else parts["train"]

    t0 = time.perf_counter()
    model = FROLS(
        order_selection=True,
        info_criteria=INFO_CRITERION,
        n_info_values=n_info_values,
        ylag=ylag,
        xlag=xlag,
        estimator=LeastSquares(),
        basis_function=Polynomial(degree=degree),
    )
    model.fit(X=u[train, None], y=y[train, None])
    frols: dict[str, Any] = {
        "fit_seconds": time.perf_counter() - t0,
        "terms": [list(row) for row in frols_terms(model.final_model, model.theta, model.err, model.n_terms)],
    }
    for name, part in parts.items():
        X, Y = u[part, None], y[part, None]
        free = model.predict(X=X, y=Y, steps_ahead=None).ravel()
        one = model.predict(X=X, y=Y, steps_ahead=1).ravel()
        frols[name] = _scores(u[part], y[part], free, one, m)

    t0 = time.perf_counter()
    theta, *_ = np.linalg.lstsq(_arx_rows(u[train], y[train], ylag, xlag), y[train][m:], rcond=None)
    names = ["1", *[f"y(k-{i})" for i in range(1, ylag + 1)], *[f"u(k-{i})" for i in range(1, xlag + 1)]]
    arx: dict[str, Any] = {
        "fit_seconds": time.perf_counter() - t0,
        "terms": [[n, float(t)] for n, t in zip(names, theta, strict=True)],
    }
    for name, part in parts.items():
        up, yp = u[part], y[part]
        with np.errstate(over="ignore", invalid="ignore"):
            free = _arx_free_run(theta, up, yp[:m], ylag, xlag)
        one = np.concatenate([yp[:m], _arx_rows(up, yp, ylag, xlag) @ theta])
        arx[name] = _scores(up, yp, free, one, m)

    return {
        "n_samples": int(y.size),
        "split": {name: [p.start, p.stop] for name, p in parts.items()},
        "settings": {
            "ylag": ylag,
            "xlag": xlag,
            "degree": degree,
            "split": [float(f) for f in split],
            "frols": {"info_criteria": INFO_CRITERION, "n_info_values": n_info_values, "estimator": "LeastSquares"},
            "arx": "affine ARX (constant term), least squares",
        },
        "frols": frols,
        "arx": arx,
    }


def despiked_before(y: np.ndarray, end: int, threshold: float | None) -> np.ndarray:
    """`y` with the single-sample spikes before sample `end` replaced (`records.despike`, as the package's
    `data.despike` does before the test part); `threshold` None: `y` unchanged."""
    return y if threshold is None else despike(y, threshold, end)[0]


def blocked_cv(u: np.ndarray, y: np.ndarray, folds: int, offsets: Sequence[int], ylag: int, xlag: int,
               degree: int, n_info_values: int, threshold: float | None) -> list[dict[str, Any]]:  # fmt: skip
    """FROLS and ARX on the blocked folds of `scripts/blocked_cv.py` (`validation.blocked_folds`, the record
    started at each offset): the training blocks, then the validation and test blocks, laid end to end
    (SysIdentPy fits one array, so the rows that span a cut between two training blocks, at most
    `max(ylag, xlag)` per cut, stay in); each fold's test free-run NRMSE."""
    m, out = max(ylag, xlag), []
    for offset in offsets:
        for i, fold in enumerate(blocked_folds(len(u) - offset, folds)):
            idx = np.concatenate([np.arange(b.start, b.stop) + offset
                                  for b in (*fold["train"], fold["val"], fold["test"])])  # fmt: skip
            n_test = fold["test"].stop - fold["test"].start
            n_val = fold["val"].stop - fold["val"].start
            yy = despiked_before(y[idx], len(idx) - n_test - m, threshold)
            split = [(len(idx) - n_test - n_val) / len(idx), n_val / len(idx), n_test / len(idx)]
            res = frols_and_arx(u[idx], yy, split, ylag, xlag, degree, n_info_values)
            out.append({"offset": offset, "fold": i, "frols": res["frols"]["test"]["free_run_nrmse"],
                        "arx": res["arx"]["test"]["free_run_nrmse"]})  # fmt: skip
    return out


def _passed(flags: dict[str, bool]) -> str:
    failed = [key for key, ok in flags.items() if not ok]
    return f"{len(flags) - len(failed)}/{len(flags)}" + (f" (failed: {', '.join(failed)})" if failed else "")


def markdown_table(result: dict[str, Any]) -> str:
    """The scores of `frols_and_arx` as a markdown table (validation and test parts)."""

    def cell(x: float | None, fmt: str) -> str:
        return "diverged" if x is None else format(x, fmt)

    lines = [
        "| model | part | samples scored | free-run NRMSE | free-run fit % | one-step NRMSE | one-step fit % "
        "| correlation tests passed |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for model, label in (("frols", f"FROLS ({len(result['frols']['terms'])} terms)"), ("arx", "ARX")):
        for part in ("validation", "test"):
            s = result[model][part]
            lines.append(
                f"| {label} | {part} | {s['n_scored']} | {cell(s['free_run_nrmse'], '.3f')} | "
                f"{cell(s['free_run_fit_percent'], '.1f')} | {cell(s['one_step_nrmse'], '.3f')} | "
                f"{cell(s['one_step_fit_percent'], '.1f')} | {_passed(s['correlation_passed'])} |"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: fit both models on a record, print the table, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", type=Path, default=None, help=f"record file (default: shipped {DEFAULT_DATASET})")
    parser.add_argument("--Ts", type=float, default=None, help="sampling period, when the file has no time column")
    parser.add_argument("--split", type=float, nargs=3, default=list(DEFAULT_SPLIT), metavar=("TRAIN", "VAL", "TEST"))
    parser.add_argument("--ylag", type=int, default=DEFAULT_LAG)
    parser.add_argument("--xlag", type=int, default=DEFAULT_LAG)
    parser.add_argument("--degree", type=int, default=DEFAULT_DEGREE)
    parser.add_argument(
        "--n-info-values",
        type=int,
        default=N_INFO_VALUES,
        help="FROLS: how many ERR-ranked candidates AIC chooses among",
    )
    parser.add_argument("--despike", type=float, default=None,
                        help="replace output spikes above this before the test part (as data.despike)")  # fmt: skip
    parser.add_argument("--folds", type=int, default=None, help="blocked cross-validation with this many folds")
    parser.add_argument("--offsets", type=int, nargs="+", default=[0], help="--folds: samples dropped from the start")
    parser.add_argument(
        "--fit-validation",
        action="store_true",
        help="fit on the train and validation parts together (as poly.selection=cv does)",
    )
    parser.add_argument("--out", type=Path, default=None, help="write the results here as JSON")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    path = args.csv if args.csv is not None else dataset_path(DEFAULT_DATASET)
    try:
        records = load_records(path, Ts=args.Ts)
    except RecordError as exc:
        parser.error(str(exc))
    if len(records) != 1:
        parser.error(f"{path} holds {len(records)} records; give a file with one")
    record = records[0]
    if args.despike is not None and not (math.isfinite(args.despike) and args.despike > 0):
        parser.error(f"--despike must be a positive number (got {args.despike})")
    if args.folds is not None:
        try:
            rows = blocked_cv(record.u, record.y, args.folds, args.offsets, args.ylag, args.xlag, args.degree,
                              args.n_info_values, args.despike)  # fmt: skip
        except ValueError as exc:
            parser.error(str(exc))
        result: dict[str, Any] = {"record": record.name, "folds": rows, "despike": args.despike}
        for model in ("frols", "arx"):
            v = [r[model] if r[model] is not None else math.inf for r in rows]
            print(f"{model}: " + " ".join(f"{x:.3f}" for x in v) + f"; median {statistics.median(v):.3f}, "
                  f"mean {statistics.fmean(v):.3f}, worst {max(v):.3f}")  # fmt: skip
    else:
        n_test_start = split_samples(record.y.size, args.split)[2].start
        y = despiked_before(record.y, n_test_start - max(args.ylag, args.xlag), args.despike)
        result = frols_and_arx(
            record.u, y, args.split, args.ylag, args.xlag, args.degree, args.n_info_values, args.fit_validation
        )
        result["record"] = {"name": record.name, "Ts": record.Ts, "despike": args.despike}
        print(markdown_table(result))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        log.info("wrote %s", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
