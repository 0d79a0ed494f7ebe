"""Does RLO earn its place? The plant model over seeds, against equal-budget baselines and a linear ARX.

    python scripts/offline_study.py [--seeds 5] [--json results.json]

For each plant (nominal (1a), full (1b)) and seed: new excitation data, then
the NarxPlant fitted four ways, all with the same budget of BP epochs
(particles x iterations x epochs of Adam) and the same final local L-BFGS
convergence of the winner:

- `rlo`: the default RLO (PSO-seeded, Baldwinian);
- `single`: one Adam run from one random start, all epochs on it;
- `multistart`: the best of H independent random starts (no PSO moves);
- `arx`: least squares on the same regressors (with a bias).

Reported on the held-out test part: free-run (30) and one-step (28) NRMSE
(RMSE / std of y). Also: the full plant with more output lags, and both
controller training methods' structure numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import numpy as np
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import build, offline, rlo
from narmax_ctrl.config import TrainOfflineConfig
from narmax_ctrl.offline.cache import objects


def load(*overrides: str) -> TrainOfflineConfig:
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        return OmegaConf.to_object(compose("train_offline", overrides=["offline.model.kind=network", *overrides]))


def fit_model(cfg: TrainOfflineConfig, method: str) -> dict:
    """Data for cfg.seed, then one way of fitting the model; test metrics."""
    torch.manual_seed(cfg.seed)
    plant, reference, settings = objects(cfg)
    d = offline.identification_data(plant, reference, settings, np.random.default_rng(cfg.seed))
    u, y, X, Y, k, parts, Xs = d.u, d.y, d.X, d.Y, d.k, d.parts, d.Xs
    kt = k[parts["test"]]
    if method == "arx":
        arx = offline.LinearARX(X[parts["train"]], Y[parts["train"]], build.narx_model(settings.model))
        m = offline.model_metrics(arx, u, y, kt, Xs["test"], predict=arx)
        return {k_: v for k_, v in m.items() if not k_.startswith("_")} | {"fit_s": 0.0}
    s = build.rlo_settings(cfg.offline.model.rlo, cfg.seed, "offline.model.rlo")
    budget = s.particles * s.iterations * s.epochs
    if method == "single":
        s = dataclasses.replace(s, particles=1, iterations=1, epochs=budget, mode="multistart")
    elif method == "multistart":
        s = dataclasses.replace(s, iterations=1, epochs=budget // s.particles, mode="multistart")
    problem = offline.narx_problem(settings, d)
    res = rlo.train(problem, s)
    m = offline.model_metrics(res.model, u, y, kt, Xs["test"])
    return {k_: v for k_, v in m.items() if not k_.startswith("_")} | {"fit_s": res.fit_s}


def summary(rows: list[dict], key: str) -> dict:
    v = [r[key] for r in rows]
    return {"median": statistics.median(v), "worst": max(v), "best": min(v), "values": v}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    plants = {"nominal": ["plant.uncertainty=false", "plant.delay=false"], "full": []}
    out: dict = {}
    for plant, ov in plants.items():
        for method in ("rlo", "single", "multistart", "arx"):
            t0 = time.perf_counter()
            rows = [fit_model(load(*ov, f"seed={s}"), method) for s in range(args.seeds)]
            out[f"{plant}/{method}"] = {
                "free_run_nrmse": summary(rows, "free_run_nrmse"),
                "one_step_nrmse": summary(rows, "one_step_nrmse"),
                "sum_abs_emod_test": summary(rows, "sum_abs_emod_test"),
                "fit_s": summary(rows, "fit_s"),
                "wall_s": time.perf_counter() - t0,
            }
            r = out[f"{plant}/{method}"]
            print(f"{plant:8s} {method:10s} free-run NRMSE median {r['free_run_nrmse']['median']:.4f} worst "
                  f"{r['free_run_nrmse']['worst']:.4f} | one-step median {r['one_step_nrmse']['median']:.4f} | "
                  f"fit {r['fit_s']['median']:.1f} s", flush=True)  # fmt: skip
    for lags in ("[1,2,3,4]", "[1,2,3,4,5,6,7,8]"):
        rows = [fit_model(load(f"offline.model.y_lags={lags}", f"seed={s}"), "rlo") for s in range(min(3, args.seeds))]
        out[f"full/rlo/y_lags={lags}"] = {"free_run_nrmse": summary(rows, "free_run_nrmse"),
                                          "one_step_nrmse": summary(rows, "one_step_nrmse")}  # fmt: skip
        r = out[f"full/rlo/y_lags={lags}"]
        print(f"full     y_lags={lags}: free-run NRMSE median {r['free_run_nrmse']['median']:.4f}, one-step "
              f"{r['one_step_nrmse']['median']:.4f}", flush=True)  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
