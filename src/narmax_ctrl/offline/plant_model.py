"""Step 2 of the offline stage: the plant model of `model.kind` fitted (`models.kinds`), scored on the test part
beside a least-squares ARX (`evaluation`), and validated (the correlation tests, the free run's divergence)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .. import models, rlo, validation
from ..config import ConfigError, StabilityCfg
from ..models import PlantModel
from ..models.kinds import Fit, kind_of
from .evaluation import LinearARX, test_metrics
from .identification import IdentificationData
from .outputs import PLANT_MODEL, Provenance, save_partial
from .settings import OfflineSettings

log = logging.getLogger(__name__)


@dataclass
class ModelFit:
    """Step 2's outcome: the fit (`models.kinds.Fit`), its test metrics beside the ARX's, the validation report."""

    fit: Fit
    metrics: dict[str, Any]
    arx: dict[str, Any]
    validation: dict[str, Any]

    @property
    def model(self) -> PlantModel:
        return self.fit.model

    @property
    def rlo(self) -> rlo.RLOResult | None:
        """The swarm's run (None: no swarm trained the model)."""
        return self.fit.rlo

    def public(self) -> dict[str, Any]:
        """The metrics that go into metrics.json (beside the controller's)."""
        mm = {k: v for k, v in self.metrics.items() if not k.startswith("_")}
        return {"model": mm, "arx": {k: v for k, v in self.arx.items() if not k.startswith("_")},
                "one_step_nrmse": mm["one_step_nrmse"], "free_run_nrmse": mm["free_run_nrmse"],
                "free_run_diverged_at": mm.get("free_run_diverged_at"),
                "fit_percent": self.validation["fit_percent"], "sum_abs_emod_test": mm["sum_abs_emod_test"],
                "model_fit_s": self.fit.fit_s, "model_fitness": self.fit.fitness,
                "model_pso_history": self.fit.history,
                **({"model_selection": self.fit.selection} if self.fit.selection else {})}  # fmt: skip


def fit_model(s: OfflineSettings, d: IdentificationData, model_rlo: rlo.RLOSettings, prov: Provenance,
              out_dir: Path) -> tuple[ModelFit, IdentificationData]:  # fmt: skip
    """Step 2: the model of `model.kind` fitted on the series-parallel regressors (`PlantKind.fit`); test
    metrics, the ARX baseline, the correlation tests. Also the data with the model's own regressors (the
    polynomial keeps only the lags it chose)."""
    u_test = d.u[d.k[d.parts["test"]]]
    if u_test.size and np.ptp(u_test) == 0:  # the correlation tests (and any judgement of the fit) need a varying input
        raise ConfigError(f"the identification data's test part holds one input value ({u_test[0]:.4g} over "
                          f"{u_test.size} samples): nothing to validate the model on; give a longer or richer "
                          "record (offline.excitation.n_samples, offline.data.split)")  # fmt: skip
    res = kind_of(s.model.kind).fit(s, d, model_rlo)
    if res.rlo is not None and res.rlo.interrupted:
        save_partial(out_dir, prov, {"model": res.rlo}, {PLANT_MODEL: res.model})
    d = res.data
    test = d.k[d.parts["test"]]
    mm = test_metrics(res.model, d)
    arx = LinearARX(d.X[d.parts["train"]], d.Y[d.parts["train"]], res.model)
    am = test_metrics(arx, d, predict=arx)
    log.info("plant model: free-run NRMSE %.4g (ARX %.4g), one-step %.4g (ARX %.4g) in %.1f s", mm["free_run_nrmse"],
             am["free_run_nrmse"], mm["one_step_nrmse"], am["one_step_nrmse"], res.fit_s)  # fmt: skip
    seen_k = np.arange(d.k[0] - d.lags.max_lag, d.k[d.parts["val"].stop - 1] + 1)  # the samples fitted and chosen on
    mm["identification_range"] = validation.record_range(d.u[seen_k], d.measured()[seen_k])
    factor = s.model.poly.stability.bound or StabilityCfg.bound
    lo, hi = mm["identification_range"]["y"]
    diverged = validation.divergence(mm["_free_run"], (0.5 * (lo + hi) - factor * (hi - lo),
                                                       0.5 * (lo + hi) + factor * (hi - lo)))  # fmt: skip
    with np.errstate(all="ignore"):
        report = validation.validation_report(d.u[test], d.measured()[test], mm["_free_run"], mm["_one_step"],
                                              residuals=models.residuals(res.model))  # fmt: skip
    report["free_run_diverged_at"] = mm["free_run_diverged_at"] = diverged
    _check_finite_model(res.model, mm)
    return ModelFit(res, mm, am, report), d


def _check_finite_model(model: nn.Module, mm: dict[str, Any]) -> None:
    """The final guard: a model with a coefficient, or a one-step test error, that is not finite is no result
    (nothing is saved); a diverging free run is a result, and is reported as one."""
    bad = next((k for k, v in model.state_dict().items() if not bool(torch.isfinite(v).all())), None)
    if bad is not None or not math.isfinite(mm["one_step_nrmse"]):
        what = f"coefficient {bad}" if bad is not None else f"one-step test NRMSE ({mm['one_step_nrmse']})"
        raise ConfigError(f"the identified plant model is not finite ({what}): nothing saved; the data's values "
                          "overflow or underflow float64 arithmetic (rescale them, e.g. to volts)")  # fmt: skip
