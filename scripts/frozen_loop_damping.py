"""How well damped is the frozen Case 3 loop of a trained offline stage? Its linearisation on the model.

    python scripts/frozen_loop_damping.py FOLDER [train-offline overrides ...]    (a few seconds)

`FOLDER` is a train-offline run (or cache entry) made with the overrides given. Frozen, Case 3 applies
`u_k = C_F(r_k, ..., r_{k-p}, u_{k-1}, ..., u_{k-q}) + u_X`, `u_X` the PI correction on `e_{k-1} =
r_{k-1} - y_{k-1}` (the default gains of `Case3Settings`). With the reference held, the loop is the
controller's recursion on the applied inputs, the PI correction and the plant, here the identified
model. At every row of the test part the script linearises the model (`d yhat_k / d u_{k-i}`,
`d yhat_k / d y_{k-j}`) and the controller (`d u_k / d u_{k-i}`) by autograd, builds the loop's
state matrix (`offline.loop`, which the offline stage's check uses) and prints percentiles of its spectral radius,
all modes and the oscillatory ones (|angle| > 0.3 rad: the slow integral mode is real), for all rows
and for the two signs of `y`. A radius near 1 is a lightly damped mode, which the real plant's echo,
delay and drift can push over the edge; the structure check of the offline stage (medians of `S` and
of `b0 du/dy`) does not see it; `controller.max_loop_radius` bounds the oscillatory radius's 99th
percentile over all rows (docs/identification.md, "Why output error on a noisy plant needs the
controller's loop check").
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import data
from narmax_ctrl.offline import cache
from narmax_ctrl.offline.identification import identification_data, undelayed
from narmax_ctrl.offline.loop import OSCILLATORY, LoopCheck


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("train_offline", overrides=args.overrides))
    plant, reference, s = cache.objects(cfg)
    torch.manual_seed(s.seed)
    d = undelayed(identification_data(plant, reference, s, np.random.default_rng(s.seed)), plant, s)
    stage = cache.load_checkpoints(cfg, args.folder)
    model, ctrl = stage.model, stage.controller
    X, _, kx = data.regressors(d.u, d.y, data.Lags(model.u_lags, model.y_lags), model.S_u, model.S_y)
    D, _, kd = data.inverse_pairs(d.u, d.y, ctrl.p, ctrl.q, ctrl.S_u, ctrl.S_y)
    k = np.intersect1d(d.k[d.parts["test"]], np.intersect1d(kx, kd))
    Xt = torch.as_tensor(X[np.searchsorted(kx, k)], dtype=torch.float32)
    Dt = torch.as_tensor(D[np.searchsorted(kd, k)], dtype=torch.float32)
    ev = np.linalg.eigvals(LoopCheck(Xt, Dt, plant.Ts, math.inf).matrices(ctrl, model))
    radius = np.abs(ev).max(-1)
    oscillatory = np.where(np.abs(np.angle(ev)) > OSCILLATORY, np.abs(ev), 0.0).max(-1)
    neg = d.y[k] < 0
    print(f"{len(k)} test rows; spectral radius of the frozen loop, percentiles 50 / 90 / 99 / 100:")
    for name, rows in (("all rows", slice(None)), ("y < 0", neg), ("y > 0", ~neg)):
        for what, r in (("all modes", radius), ("oscillatory", oscillatory)):
            print(f"  {name:9s} {what:12s}", " / ".join(f"{v:.4f}" for v in np.percentile(r[rows], [50, 90, 99, 100])))


if __name__ == "__main__":
    main()
