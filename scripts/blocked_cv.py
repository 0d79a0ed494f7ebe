"""Blocked cross-validation of the plant model on a measured record: how well it simulates stretches it never saw.

    python scripts/blocked_cv.py [--folds 5] [--out DIR] [OVERRIDE ...]     (default: experiment=buck_measured)

The record of `data.path` (of the `train-offline` configuration the overrides compose) is cut into
`--folds` contiguous blocks (`validation.blocked_folds`). Fold `i` is scored on block `i`, chooses the
model size on the block before it and fits on the others, each block a record of its own (no regressor
spans a cut). With five folds that is the usual 60 / 20 / 20 split of `data.split`, rotated, so every
stretch of the record is a test part once. Each fold is the offline stage of the same configuration
(`offline.measured.train_records`, outputs in `OUT/offset_<o>/fold_<i>`), `data.despike` and `model.poly.*`
included; the fold's split fractions are set so that the parts are exactly its blocks.

Prints the test free-run NRMSE and fit % of each fold, beside the stage's least-squares ARX, with the
median, mean and worst; writes them to `OUT/cv.json` and as bars to `OUT/cv.png`. The shipped record's
figures are in docs/identification.md ("The measured buck record"). A single held-out split of a short record
can mislead: on this one, moving a row or two between the parts moves the test free run by 0.1.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import statistics
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_module
from hydra.errors import HydraException
from matplotlib.figure import Figure
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import artifacts, validation
from narmax_ctrl.config import TrainOfflineConfig
from narmax_ctrl.offline.cache import measured_records, settings, validate
from narmax_ctrl.offline.identification import model_lags
from narmax_ctrl.offline.measured import train_records
from narmax_ctrl.records import Record

log = logging.getLogger("blocked_cv")


def run(overrides: list[str], folds: int, out: Path, offsets: list[int]) -> dict:
    """Every fold's offline stage on the record of the composed configuration, the record started at each
    of `offsets` (samples dropped from its start, which moves every cut); the scores by fold."""
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg: TrainOfflineConfig = OmegaConf.to_object(compose("train_offline", overrides))
    validate(cfg)
    if not cfg.offline.data.path:
        raise ValueError("no record: give offline.data.path=FILE (or experiment=buck_measured)")
    records = measured_records(cfg.offline.data, "offline.data")
    if len(records) != 1:
        raise ValueError(f"{cfg.offline.data.path} holds {len(records)} records; give a file with one")
    rec, s = records[0], settings(cfg)
    m = model_lags(s.model).max_lag
    results = []
    runs = [(o, i, f) for o in offsets for i, f in enumerate(validation.blocked_folds(len(rec.u) - o, folds))]
    for offset, i, fold in runs:
        blocks = [slice(b.start + offset, b.stop + offset) for b in (*fold["train"], fold["val"], fold["test"])]
        recs = [Record(rec.u[b], rec.y[b], rec.Ts, f"{rec.name}[{b.start}:{b.stop}]") for b in blocks]
        rows = [b.stop - b.start - m for b in blocks]
        n_train, n_val = sum(rows[:-2]), rows[-2]
        split = [n_train / sum(rows), n_val / sum(rows), 1.0 - (n_train + n_val) / sum(rows)]
        s_fold = dataclasses.replace(s, data=dataclasses.replace(s.data, split=split))
        res = train_records(recs, s_fold, out / f"offset_{offset}" / f"fold_{i}")
        mm = res.metrics
        results.append({"offset": offset, "fold": i, "test": [blocks[-1].start, blocks[-1].stop],
                        "free_run_nrmse": mm["free_run_nrmse"], "fit_percent": mm["fit_percent"],
                        "one_step_nrmse": mm["one_step_nrmse"], "arx_free_run_nrmse": mm["arx"]["free_run_nrmse"],
                        "n_terms": mm["model_selection"]["n_terms"] if "model_selection" in mm else None})  # fmt: skip
    return {"record": rec.name, "folds": folds, "overrides": overrides, "results": results}


def figure(cv: dict) -> Figure:
    """The test free-run NRMSE of each fold, the model beside the stage's ARX, with the model's median."""
    res = cv["results"]
    x = np.arange(len(res))
    fig = Figure(figsize=(max(6.0, 0.35 * len(res) + 2.0), 3.2), layout="constrained")
    ax = fig.subplots()
    for dx, key, label, color in ((-0.2, "free_run_nrmse", "model", "tab:blue"),
                                  (0.2, "arx_free_run_nrmse", "ARX (the stage's)", "tab:gray")):  # fmt: skip
        v = np.array([r[key] for r in res], dtype=float)
        ax.bar(x + dx, np.where(np.isfinite(v), v, np.nan), 0.4, label=label, color=color)
        for i in np.flatnonzero(~np.isfinite(v)):  # a free run that diverged has no bar
            ax.text(x[i] + dx, 0.0, "diverged", rotation=90, fontsize=6, ha="center", va="bottom")
    med = statistics.median(r["free_run_nrmse"] if math.isfinite(r["free_run_nrmse"]) else math.inf for r in res)
    ax.axhline(med, color="tab:blue", linestyle="--", linewidth=1, label="model median")
    ax.set_xticks(x, [f"{r['offset']}/{r['fold']}" for r in res], rotation=90, fontsize=7)
    ax.set_xlabel("offset / fold (test block)")
    ax.set_ylabel("test free-run NRMSE")
    ax.set_title(f"{cv['record']}: blocked cross-validation, {len(res)} folds")
    ax.legend(fontsize=8)
    return fig


def summary(values: list[float]) -> str:
    """Median, mean and worst of the folds' NRMSE; a fold whose free run diverged counts as infinite."""
    v = [x if math.isfinite(x) else math.inf for x in values]
    diverged = sum(math.isinf(x) for x in v)
    return (f"median {statistics.median(v):.3f}, mean {statistics.fmean(v):.3f}, worst {max(v):.3f}"
            + (f" ({diverged} diverged)" if diverged else ""))  # fmt: skip


def main() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("outputs/blocked_cv"))
    parser.add_argument("--offsets", type=int, nargs="+", default=[0], help="samples dropped from the start, each")
    parser.add_argument("overrides", nargs="*", help="train-offline overrides (default: experiment=buck_measured)")
    a = parser.parse_args()
    try:
        cv = run(a.overrides or ["experiment=buck_measured"], a.folds, a.out, a.offsets)
    except (HydraException, OmegaConfBaseException, ValueError, OSError) as exc:  # ConfigError is a ValueError
        raise SystemExit(f"blocked_cv: {' '.join(str(exc).split())}") from None
    print(f"{cv['record']}, {a.folds} folds, {' '.join(cv['overrides'])}")
    print("| offset | fold | test samples | free-run NRMSE | fit % | terms | ARX free-run NRMSE |")
    print("|---|---|---|---|---|---|---|")
    for r in cv["results"]:
        print(f"| {r['offset']} | {r['fold']} | {r['test'][0]}-{r['test'][1]} | {r['free_run_nrmse']:.3f} | "
              f"{r['fit_percent']:.1f} | {r['n_terms']} | {r['arx_free_run_nrmse']:.3f} |")  # fmt: skip
    print("model:", summary([r["free_run_nrmse"] for r in cv["results"]]))
    print("ARX:  ", summary([r["arx_free_run_nrmse"] for r in cv["results"]]))
    a.out.mkdir(parents=True, exist_ok=True)
    artifacts.write_json(a.out / "cv.json", cv)  # a diverged fold's NRMSE as null
    figure(cv).savefig(a.out / "cv.png", dpi=120)
    print(f"wrote {a.out / 'cv.json'} and {a.out / 'cv.png'}")


if __name__ == "__main__":
    main()
