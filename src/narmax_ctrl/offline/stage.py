"""The offline stage (Section 3.2, Steps 1-3) on built objects: plant and reference in, checkpoints out.

`train(plant, reference, settings, out_dir)`:

1. excite the plant and check condition (27) and the input coverage (`identification`);
2. fit the plant model of `model.kind` (`models.kinds`: `NarxPlant` (28) by RLO, `PolyNarx` by forward
   selection) on series-parallel regressors, evaluate it one-step and free-run (30) on the test part,
   beside a least-squares ARX (`evaluation`);
3. fit `FuzzyController` (6a) as an inverse by RLO, `direct` on the exchanged pairs (29) or
   `specialized` through the frozen model, and check its structure (`inverse`);
4. write checkpoints, metrics, figures and TensorBoard events into `out_dir`.

The configuration-level cache (`offline.cache`) calls this and keeps a copy by configuration hash.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .. import arguments as arg
from .. import artifacts, build, checkpoint, data, models, plots, rlo, tb, validation
from ..config import ConfigError, StabilityCfg, check_controller, check_model
from ..config.rules import under
from ..echo import Echo
from ..models import FuzzyController, PlantModel
from ..models.kinds import Fit, kind_of
from ..plants import Plant
from ..records import Record
from ..signals import Reference
from . import scales
from .evaluation import LinearARX, test_metrics
from .identification import (
    IdentificationData,
    identification_data,
    record_data,
    reference_period,
    undelayed,
)
from .inverse import inverse_problem, train_controller
from .loop import LoopCheck
from .settings import OfflineSettings, identification_only

log = logging.getLogger(__name__)

PLANT_MODEL, CONTROLLER = "plant_model", "controller"
FIGURE_DPI = 120


@dataclass
class OfflineResult:
    model: PlantModel
    controller: FuzzyController | None  # None: a model identified from measured records only
    metrics: dict[str, Any]
    cache_dir: Path  # the folder its checkpoints are in
    config_hash: str
    Ts: float  # the period it was identified at

    @property
    def echo(self) -> Echo | None:
        """The echo the model carries (`model.echo`), from the model's metrics."""
        e = self.metrics.get("model", {}).get("echo")
        return Echo.from_dict(e) if e else None


@dataclass(frozen=True)
class Provenance:
    """What a checkpoint records of where it came from: the configuration and its hash."""

    config: dict[str, Any]
    config_hash: str

    @classmethod
    def of(cls, plant: Plant, reference: Reference, settings: OfflineSettings) -> Provenance:
        """For a stage trained without a configuration (the Python API): the settings and the objects' types."""
        config = {"plant": type(plant).__qualname__, "Ts": plant.Ts, "reference": repr(reference),
                  "settings": dataclasses.asdict(settings)}  # fmt: skip
        return cls(config, hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16])


def resolved(settings: OfflineSettings, plant: Plant, reference: Reference) -> OfflineSettings:
    """The settings with the model's scalers filled in from the plant's scales (`scales`), and output error
    (`model.poly.output_error: null`) on where the plant adds measurement noise."""
    r = reference_period(reference, plant.Ts, settings.excitation.n_samples)
    check_kind(settings)
    model = scales.model_scalers(settings.model, scales.scales(plant, r, settings.u_bounds))
    if model.poly.output_error is None:
        noisy = (getattr(plant, "noise_std", 0.0) or 0.0) > 0  # a plug-in plant need not say
        model = dataclasses.replace(model, poly=dataclasses.replace(model.poly, output_error=noisy))
    return dataclasses.replace(settings, model=with_selection(model, "validation"))


def with_selection(model: Any, auto: str) -> Any:
    """`model` (a `ModelCfg`) with `poly.selection: auto` resolved to `auto`."""
    if model.poly.selection != "auto":
        return model
    return dataclasses.replace(model, poly=dataclasses.replace(model.poly, selection=auto))


def check_kind(settings: OfflineSettings) -> None:
    """`model.kind` names a kind of `models.kinds` (a `ConfigError` otherwise)."""
    kind_of(settings.model.kind)


def check(settings: OfflineSettings) -> tuple[rlo.RLOSettings, rlo.RLOSettings]:
    """Structure errors before any simulation (the models, RLO, the split); the two RLO settings."""
    s = settings
    model_rlo = build.rlo_settings(s.model.rlo, s.seed, "offline.model.rlo")
    ctrl_rlo = build.rlo_settings(s.controller.rlo, s.seed + 1, "offline.controller.rlo")
    with under("offline"):  # settings given from Python; a configuration's passed them already (config.validate)
        check_model(s.model)
        check_controller(s.controller)
    build.narx_model(s.model)  # the lags, scalers, width and activation in range, whatever the kind
    kind_of(s.model.kind).check(s.model)
    build.fuzzy_controller(s.controller, s.model.S_u, s.model.S_y, s.u_bounds)
    try:
        data.Lags(tuple(s.model.u_lags), tuple(s.model.y_lags))
        data.split(1000, s.data.split)
    except ValueError as exc:
        raise ConfigError(f"offline.model / offline.data: {exc}") from exc
    return model_rlo, ctrl_rlo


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
        _save_partial(out_dir, prov, {"model": res.rlo}, {PLANT_MODEL: res.model})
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


def write_outputs(out_dir: Path, figs: dict[str, Any], results: dict[str, rlo.RLOResult | None], prov: Provenance,
                  metrics: dict[str, Any], report: dict[str, Any]) -> None:  # fmt: skip
    """metrics.json (first: it survives a full disk), validation.json, figures, TensorBoard (each figure drawn
    once, for its PNG file and TensorBoard; `results`: the RLO runs, None for a model no swarm trained)."""
    figs = figs | {"correlation": validation.correlation_figure(report)}
    images = functools.cache(lambda: {name: plots.render(fig, FIGURE_DPI) for name, fig in figs.items()})

    def figures() -> None:
        (out_dir / "figures").mkdir(parents=True, exist_ok=True)
        for name, image in images().items():
            plots.save_png(out_dir / "figures" / f"{name}.png", image, FIGURE_DPI)

    try:
        artifacts.write_outputs(out_dir, metrics, {
            "validation.json": lambda: artifacts.write_json(out_dir / "validation.json",
                                                            validation.report_to_json(report)),
            "figures": figures,
            "tb": lambda: tb.write_offline(out_dir / "tb", runs(results), images(), tb.flatten(prov.config), metrics),
        })  # fmt: skip
    finally:
        for fig in figs.values():
            plots.close(fig)


@contextlib.contextmanager
def thread_limits(n: int) -> Iterator[None]:
    """torch on `n` threads inside the block (the trained weights depend on it) and NumPy's BLAS on one, as
    before after it. The BLAS calls here are small least-squares problems that more threads do not speed up,
    and OpenBLAS's threads spin between calls: on a machine shared with other jobs they wait for each other's
    time slices, and the polynomial selection takes several times longer."""
    from threadpoolctl import threadpool_limits

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        torch.set_num_threads(before)


def folder_argument(out_dir: Any, name: str = "out_dir") -> Path:
    """`out_dir` as a path: a non-empty string or a path-like (a `TypeError` or `ValueError` naming it)."""
    arg.instance(out_dir, name, str | Path, "a folder (a str or a pathlib.Path)")
    arg.require(bool(str(out_dir).strip()), name, "a folder (empty would write into the working directory)", out_dir)
    return Path(out_dir)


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
    model = fit.model

    # Step 3: inverse controller
    c = s.controller
    problem, (D_test, u_test, k_ctrl), (X_loop, D_loop) = inverse_problem(s, d, model)
    loop = None if c.max_loop_radius is None else LoopCheck(X_loop, D_loop, plant.Ts, c.max_loop_radius)

    def interrupted(res: rlo.RLOResult) -> None:
        _save_partial(out_dir, prov, {"model": fit.rlo, "controller": res},
                      {PLANT_MODEL: model, CONTROLLER: res.model}, {"model": fit.metrics, "arx": fit.arx})  # fmt: skip

    res_c, structure, attempts = train_controller(problem, ctrl_rlo, c.retries, s.progress, model, D_test,
                                                  d.Xs["test"], interrupted, loop)  # fmt: skip
    attempts, training = [a | {"training": c.training} for a in attempts], c.training
    if not structure["accepted"] and c.fallback not in (None, c.training):
        log.warning("controller: no %s training passed the structure check; training it %s "
                    "(offline.controller.fallback)", c.training, c.fallback)  # fmt: skip
        problem = inverse_problem(s, d, model, c.fallback)[0]
        res_f, structure_f, more = train_controller(problem, ctrl_rlo, c.retries, s.progress, model, D_test,
                                                    d.Xs["test"], interrupted, loop)  # fmt: skip
        attempts += [a | {"training": c.fallback} for a in more]
        if structure_f["accepted"]:  # else the nearest of the first method stays
            res_c, structure, training = res_f, structure_f, c.fallback
    ctrl: FuzzyController = res_c.model
    for p in model.parameters():
        p.requires_grad_(True)
    with torch.no_grad():
        u_fit = ctrl(D_test).double().numpy()

    metrics: dict[str, Any] = {
        "config_hash": prov.config_hash,
        "excitation": d.report.as_dict() | {"lo": d.levels[0], "hi": d.levels[1]},
        "scalers": {"S_u": s.model.S_u, "S_y": s.model.S_y},
        **fit.public(),
        "controller_training": training,
        "controller_fit_rmse": float(np.sqrt(np.mean((u_fit - u_test) ** 2))),
        "controller_structure": structure,
        "controller_attempts": attempts,
        "controller_fit_s": sum(a["fit_s"] for a in attempts),
        "controller_fitness": res_c.fitness,
        "controller_pso_history": res_c.history,
    }
    if d.echo_estimate is not None:
        metrics["echo_estimate"] = d.echo_estimate
    metrics["fit_s"] = time.perf_counter() - t_start
    result = OfflineResult(model, ctrl, metrics, out_dir, prov.config_hash, plant.Ts)
    save(out_dir, result, prov)
    mm, t = fit.metrics, d.times(plant.Ts)
    figs = {
        "model_fit": plots.model_fit_figure(t[test], d.measured()[test], mm["_one_step"], mm["_free_run"]),
        "controller_fit": plots.inverse_fit_figure(t[k_ctrl], u_test, u_fit, training),
        "fitness": plots.fitness_figure({"plant model": fit.fit.history, "controller": res_c.history}),
    }
    write_outputs(out_dir, figs, {"model": fit.rlo, "controller": res_c}, prov, metrics, fit.validation)
    return result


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


def save(folder: Path, result: OfflineResult, prov: Provenance) -> None:
    """The two checkpoints and metrics.json into `folder`."""
    m, c = result.model, result.controller
    checkpoint.save(folder / f"{PLANT_MODEL}.pt", PLANT_MODEL, m, m.structure(), prov.config, prov.config_hash,
                    {**result.metrics["model"], "Ts": result.Ts})  # fmt: skip
    checkpoint.save(folder / f"{CONTROLLER}.pt", CONTROLLER, c, c.structure(), prov.config, prov.config_hash,
                    result.metrics["controller_structure"])  # fmt: skip
    artifacts.write_json(folder / "metrics.json", result.metrics)


def runs(results: dict[str, rlo.RLOResult | None]) -> dict[str, rlo.RLOResult]:
    """The RLO runs among `results` (a model fitted without a swarm has none)."""
    return {k: r for k, r in results.items() if r is not None}


def _save_partial(out_dir: Path, prov: Provenance, results: dict[str, rlo.RLOResult | None],
                  models: dict[str, nn.Module], metrics: dict[str, Any] | None = None) -> None:  # fmt: skip
    """Ctrl-C: keep what was trained (best so far) in the run folder, never in the cache; then stop."""
    for kind, m in models.items():
        checkpoint.save(out_dir / f"{kind}.pt", kind, m, m.structure(), prov.config, prov.config_hash,
                        {"interrupted": True})  # fmt: skip
    partial = {"interrupted": True, "config_hash": prov.config_hash,
               "finished": [k for k, r in results.items() if r is None or not r.interrupted],
               "pso_history": {k: [] if r is None else r.history for k, r in results.items()}}  # fmt: skip
    for part, m in (metrics or {}).items():
        partial[part] = {k: v for k, v in m.items() if not k.startswith("_")}
    tb.write_offline(out_dir / "tb", runs(results), {}, tb.flatten(prov.config), None)
    artifacts.write_json(out_dir / "metrics.json", partial)
    log.warning("interrupted: the partial offline stage is in %s (not cached)", out_dir.resolve())
    raise KeyboardInterrupt
