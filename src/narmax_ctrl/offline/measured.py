"""The offline stage on measured records (`train_records`): the plant model alone, no plant to simulate and no
reference to track."""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import torch

from .. import artifacts, checkpoint, plots
from ..records import Record
from . import scales
from .identification import record_data, undelayed
from .outputs import PLANT_MODEL, OfflineResult, Provenance, write_outputs
from .plant_model import fit_model
from .prepare import check, check_kind, thread_limits, with_selection
from .settings import OfflineSettings, identification_only

log = logging.getLogger(__name__)


def train_records(records: list[Record], settings: OfflineSettings, out_dir: Path | str,
                  provenance: Provenance | None = None) -> OfflineResult:  # fmt: skip
    """The plant model alone, identified from measured records (no plant to simulate, no reference to track:
    `controller` is None). Outputs as `train`'s, the controller's left out."""
    with thread_limits(settings.threads):
        return _train_records(records, settings, Path(out_dir), provenance)


def _train_records(records: list[Record], settings: OfflineSettings, out_dir: Path,
                   provenance: Provenance | None) -> OfflineResult:  # fmt: skip
    t_start = time.perf_counter()
    check_kind(settings)
    s = identification_only(settings)
    s = dataclasses.replace(s, model=with_selection(scales.model_scalers(s.model, scales.record_scales(records)), "cv"))
    model_rlo, _ = check(s)
    prov = provenance or Provenance(dataclasses.asdict(s), "")
    artifacts.check_writable(out_dir)
    torch.manual_seed(s.seed)
    d = undelayed(record_data(records, s), None, s, records[0].Ts)
    fit, d = fit_model(s, d, model_rlo, prov, out_dir)
    test = d.k[d.parts["test"]]
    metrics = {"config_hash": prov.config_hash, "records": [{"name": r.name, "n_samples": len(r.u), "Ts": r.Ts}
                                                             for r in records],
               "scalers": {"S_u": s.model.S_u, "S_y": s.model.S_y}, **fit.public()}  # fmt: skip
    if d.echo_estimate is not None:
        metrics["echo_estimate"] = d.echo_estimate
    if s.data.despike is not None:
        metrics["despiked"] = {"threshold": s.data.despike, "samples": d.despiked}
    metrics["fit_s"] = time.perf_counter() - t_start
    checkpoint.save(out_dir / f"{PLANT_MODEL}.pt", PLANT_MODEL, fit.model, fit.model.structure(), prov.config,
                    prov.config_hash, {**metrics["model"], "Ts": records[0].Ts})  # fmt: skip
    mm = fit.metrics
    figs = {"model_fit": plots.model_fit_figure((test + 1) * records[0].Ts, d.y[test], mm["_one_step"],
                                                mm["_free_run"])}  # fmt: skip
    if fit.fit.history:  # a swarm's (the polynomial has none)
        figs["fitness"] = plots.fitness_figure({"plant model": fit.fit.history})
    write_outputs(out_dir, figs, {"model": fit.rlo}, prov, metrics, fit.validation)
    log.info("identified from %d record(s): fit %.1f %% (free run, test part); no controller: a measured record "
             "gives no reference to track. Case 3 trains its controller on a simulated plant, whose reference sets "
             "the target range: plant=... scenario=... (your own plant and reference as plug-ins: README, 'Bring "
             "your own plant')", len(records), fit.validation["fit_percent"])  # fmt: skip
    return OfflineResult(fit.model, None, metrics, out_dir, prov.config_hash, records[0].Ts)
