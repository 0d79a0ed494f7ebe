"""The offline stage (Section 3.2, Steps 1-3) on built objects: plant and reference in, checkpoints out.

`train(plant, reference, settings, out_dir)`, its settings resolved and checked first (`prepare`):

1. excite the plant and check condition (27) and the input coverage (`identification`);
2. fit the plant model of `model.kind` (`models.kinds`: `NarxPlant` (28) by RLO, `PolyNarx` by forward
   selection) on series-parallel regressors, evaluate it one-step and free-run (30) on the test part,
   beside a least-squares ARX (`plant_model`, `evaluation`);
3. fit `FuzzyController` (6a) as an inverse by RLO, `direct` on the exchanged pairs (29) or
   `specialized` through the frozen model, and check its structure (`inverse`);
4. write checkpoints, metrics, figures and TensorBoard events into `out_dir` (`outputs`).

Measured records instead of a plant: `measured.train_records`. The configuration-level cache (`offline.cache`)
calls these and keeps a copy by configuration hash.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import arguments as arg
from .. import artifacts, plots, rlo
from ..plants import Plant
from ..signals import Reference
from .identification import identification_data, undelayed
from .inverse import fit_controller
from .outputs import CONTROLLER, PLANT_MODEL, OfflineResult, Provenance, save, save_partial, write_outputs
from .plant_model import fit_model
from .prepare import check, folder_argument, resolved, thread_limits
from .settings import OfflineSettings

log = logging.getLogger(__name__)


def train(plant: Plant, reference: Reference, settings: OfflineSettings, out_dir: Path | str,
          provenance: Provenance | None = None) -> OfflineResult:  # fmt: skip
    """Run the offline stage for `plant` and `reference`; checkpoints and outputs go to `out_dir`."""
    arg.instance(plant, "plant", Plant, "a Plant (BuckConverter, HeatedTank or a subclass of narmax_ctrl.Plant)")
    arg.instance(reference, "reference", Reference, "a Reference (Sine, Step, Tabulated or a subclass)")
    arg.instance(settings, "settings", OfflineSettings, "an OfflineSettings")
    out_dir = folder_argument(out_dir)
    arg.instance(provenance, "provenance", Provenance | None, "a Provenance or None")
    with thread_limits(settings.threads):
        return _train(plant, reference, settings, Path(out_dir), provenance)


def _train(plant: Plant, reference: Reference, settings: OfflineSettings, out_dir: Path,
           provenance: Provenance | None) -> OfflineResult:  # fmt: skip
    t_start = time.perf_counter()
    s = resolved(settings, plant, reference)
    model_rlo, ctrl_rlo = check(s)
    prov = provenance or Provenance.of(plant, reference, settings)
    artifacts.check_writable(out_dir)
    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)

    # Step 1: excitation and data
    d = undelayed(identification_data(plant, reference, s, rng), plant, s, plant.Ts)
    test = d.k[d.parts["test"]]

    # Step 2: plant model
    fit, d = fit_model(s, d, model_rlo, prov, out_dir)

    # Step 3: inverse controller
    def interrupted(res: rlo.RLOResult) -> None:
        save_partial(out_dir, prov, {"model": fit.rlo, "controller": res}, {PLANT_MODEL: fit.model,
                     CONTROLLER: res.model}, {"model": fit.metrics, "arx": fit.arx})  # fmt: skip

    ctrl = fit_controller(s, d, fit.model, ctrl_rlo, plant.Ts, interrupted)

    metrics: dict[str, Any] = {
        "config_hash": prov.config_hash,
        "excitation": d.report.as_dict() | {"lo": d.levels[0], "hi": d.levels[1]},
        "scalers": {"S_u": s.model.S_u, "S_y": s.model.S_y},
        **fit.public(),
        **ctrl.public(),
    }
    if d.echo_estimate is not None:
        metrics["echo_estimate"] = d.echo_estimate
    metrics["fit_s"] = time.perf_counter() - t_start
    result = OfflineResult(fit.model, ctrl.model, metrics, out_dir, prov.config_hash, plant.Ts)
    save(out_dir, result, prov)
    mm, t = fit.metrics, d.times(plant.Ts)
    figs = {
        "model_fit": plots.model_fit_figure(t[test], d.measured()[test], mm["_one_step"], mm["_free_run"]),
        "controller_fit": plots.inverse_fit_figure(t[ctrl.k_test], ctrl.u_test, ctrl.u_fit, ctrl.training),
        "fitness": plots.fitness_figure({"plant model": fit.fit.history, "controller": ctrl.result.history}),
    }
    write_outputs(out_dir, figs, {"model": fit.rlo, "controller": ctrl.result}, prov, metrics, fit.validation)
    return result
