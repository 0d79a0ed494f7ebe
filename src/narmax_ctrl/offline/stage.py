"""The offline stage (Section 3.2, Steps 1-3) on built objects: plant and reference in, checkpoints out.

`train(plant, reference, settings, out_dir)`:

1. excite the plant and check condition (27) and the input coverage (`identification`);
2. fit `NarxPlant` (28) by RLO on series-parallel regressors, evaluate it one-step and free-run (30)
   on the test part, beside a least-squares ARX (`evaluation`);
3. fit `FuzzyController` (6a) as an inverse by RLO, `direct` on the exchanged pairs (29) or
   `specialized` through the frozen model, and check its structure;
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
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .. import artifacts, build, checkpoint, data, limits, models, plots, rlo, tb, validation
from ..config import ConfigError, StabilityCfg, check_poly
from ..echo import Echo
from ..models import FuzzyController, NarxPlant
from ..plants import Plant
from ..records import Record
from ..signals import Reference
from . import crossval, scales, structure
from .evaluation import LinearARX, inverse_structure, segments, test_metrics
from .identification import (
    IdentificationData,
    identification_data,
    record_data,
    reference_period,
    split_parts,
    tensors,
    undelayed,
)
from .loop import LoopCheck
from .problems import DirectInverseProblem, NarxProblem, SpecializedInverseProblem
from .settings import OfflineSettings, check_model_kind, identification_only

log = logging.getLogger(__name__)

PLANT_MODEL, CONTROLLER = "plant_model", "controller"
TRAININGS = ("direct", "specialized")
FIGURE_DPI = 120


@dataclass
class OfflineResult:
    model: NarxPlant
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
    """`check_model_kind`, a bad kind a `ConfigError`."""
    try:
        check_model_kind(settings)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


def check(settings: OfflineSettings) -> tuple[rlo.RLOSettings, rlo.RLOSettings]:
    """Structure errors before any simulation (the models, RLO, the split); the two RLO settings."""
    s = settings
    model_rlo = build.rlo_settings(s.model.rlo, s.seed, "model.rlo")
    ctrl_rlo = build.rlo_settings(s.controller.rlo, s.seed + 1, "controller.rlo")
    if s.controller.training not in TRAININGS:
        raise ConfigError(f"controller.training must be one of {TRAININGS} (got {s.controller.training!r})")
    if s.controller.fallback not in (*TRAININGS, None):  # also refused with the configuration (config.checks)
        raise ConfigError(f"controller.fallback must be one of {TRAININGS} or null (got {s.controller.fallback!r})")
    build.narx_model(s.model)
    if s.model.kind == "polynomial":
        try:
            check_poly(s.model.poly)
        except ValueError as exc:
            raise ConfigError(f"model.{exc}") from exc
    build.fuzzy_controller(s.controller, s.model.S_u, s.model.S_y, s.u_bounds)
    try:
        data.Lags(tuple(s.model.u_lags), tuple(s.model.y_lags))
        data.split(1000, s.data.split)
    except ValueError as exc:
        raise ConfigError(f"model/data: {exc}") from exc
    return model_rlo, ctrl_rlo


def narx_problem(s: OfflineSettings, d: IdentificationData) -> NarxProblem:
    """Step 2 as an RLO problem: shuffled training pairs, validation free run."""
    loader = data.make_loader(d.X[d.parts["train"]], d.Y[d.parts["train"]], s.data.batch_size, s.seed)
    runs = [(d.u[a:b], d.y[a:b]) for a, b in segments(d.k[d.parts["val"]], d.lags.max_lag)]
    return NarxProblem(s.model, d.Xs, d.Ys, loader, runs if s.model.val_free_run else None)


def inverse_problem(s: OfflineSettings, d: IdentificationData, model: NarxPlant,
                    training: str | None = None,
                    ) -> tuple[rlo.Problem, Any, tuple[torch.Tensor, torch.Tensor]]:  # fmt: skip
    """Step 3 as an RLO problem (by `training`, default `controller.training`); also the test part's data
    vectors, targets and sample indices; and the test part's model regressors and data vectors on the same
    rows (`loop.LoopCheck`)."""
    c, S_u, S_y = s.controller, s.model.S_u, s.model.S_y
    training = training or c.training

    def new_ctrl(generator: torch.Generator | None = None) -> FuzzyController:
        return build.fuzzy_controller(c, S_u, S_y, s.u_bounds, generator)

    h_bounds = (s.u_bounds[0] * S_u, s.u_bounds[1] * S_u)  # the consequents' range (u = h / S_u)
    D, Uk, kd = data.inverse_pairs(d.u, d.y, c.p, c.q, S_u, S_y)
    dparts = split_parts(len(kd), s.data.split)
    Ds, Us = tensors({p: D[sl] for p, sl in dparts.items()}), tensors({p: Uk[sl] for p, sl in dparts.items()})
    # the controller's data vectors aligned with the model's regressors on the same k
    k_common = np.intersect1d(d.k, kd)
    Dc, Xc, Yc = D[np.searchsorted(kd, k_common)], d.X[np.searchsorted(d.k, k_common)], d.y[k_common]
    cparts = split_parts(len(k_common), s.data.split)
    Dt, Xt, Yt = (tensors({p: A[sl] for p, sl in cparts.items()}) for A in (Dc, Xc, Yc))
    if training == "direct":
        loader = data.make_loader(D[dparts["train"]], Uk[dparts["train"]], s.data.batch_size, s.seed)
        problem: rlo.Problem = DirectInverseProblem(new_ctrl, h_bounds, Ds, Us, loader)
    else:
        problem = SpecializedInverseProblem(new_ctrl, h_bounds, model, Dt, Xt, Yt, s.data.batch_size, s.seed)
    return problem, (Ds["test"], Uk[dparts["test"]], kd[dparts["test"]]), (Xt["test"], Dt["test"])


@dataclass
class ModelFit:
    """Step 2's outcome: the model, its RLO run, its test metrics beside the ARX's, the validation report."""

    model: NarxPlant
    rlo: rlo.RLOResult
    metrics: dict[str, Any]
    arx: dict[str, Any]
    validation: dict[str, Any]
    selection: dict[str, Any] | None = None  # the polynomial's terms and how they were chosen

    def public(self) -> dict[str, Any]:
        """The metrics that go into metrics.json (beside the controller's)."""
        mm = {k: v for k, v in self.metrics.items() if not k.startswith("_")}
        return {"model": mm, "arx": {k: v for k, v in self.arx.items() if not k.startswith("_")},
                "one_step_nrmse": mm["one_step_nrmse"], "free_run_nrmse": mm["free_run_nrmse"],
                "free_run_diverged_at": mm.get("free_run_diverged_at"),
                "fit_percent": self.validation["fit_percent"], "sum_abs_emod_test": mm["sum_abs_emod_test"],
                "model_fit_s": self.rlo.fit_s, "model_fitness": self.rlo.fitness,
                "model_pso_history": self.rlo.history,
                **({"model_selection": self.selection} if self.selection else {})}  # fmt: skip


def fit_model(s: OfflineSettings, d: IdentificationData, model_rlo: rlo.RLOSettings, prov: Provenance,
              out_dir: Path) -> tuple[ModelFit, IdentificationData]:  # fmt: skip
    """Step 2: the network by RLO (or the polynomial by forward selection) on the series-parallel
    regressors; test metrics, the ARX baseline, the correlation tests. Also the data with the model's
    own regressors (the polynomial keeps only the lags it chose)."""
    u_test = d.u[d.k[d.parts["test"]]]
    if u_test.size and np.ptp(u_test) == 0:  # the correlation tests (and any judgement of the fit) need a varying input
        raise ConfigError(f"the identification data's test part holds one input value ({u_test[0]:.4g} over "
                          f"{u_test.size} samples): nothing to validate the model on; give a longer or richer "
                          "record (excitation.n_samples, data.split)")  # fmt: skip
    selection = None
    if s.model.kind == "polynomial":
        res, d, selection = fit_polynomial(s, d)
    else:
        res = fit_network(s, d, model_rlo, prov, out_dir)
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
    return ModelFit(res.model, res, mm, am, report, selection), d


def _check_finite_model(model: nn.Module, mm: dict[str, Any]) -> None:
    """The final guard: a model with a coefficient, or a one-step test error, that is not finite is no result
    (nothing is saved); a diverging free run is a result, and is reported as one."""
    bad = next((k for k, v in model.state_dict().items() if not bool(torch.isfinite(v).all())), None)
    if bad is not None or not math.isfinite(mm["one_step_nrmse"]):
        what = f"coefficient {bad}" if bad is not None else f"one-step test NRMSE ({mm['one_step_nrmse']})"
        raise ConfigError(f"the identified plant model is not finite ({what}): nothing saved; the data's values "
                          "overflow or underflow float64 arithmetic (rescale them, e.g. to volts)")  # fmt: skip


def fit_network(s: OfflineSettings, d: IdentificationData, model_rlo: rlo.RLOSettings, prov: Provenance,
                out_dir: Path) -> rlo.RLOResult:  # fmt: skip
    """`NarxPlant` by RLO (PSO seeding, back-propagation)."""
    # the largest arrays RLO allocates: every particle's hidden drive over the validation free run (float64),
    # and the full-batch activations and their gradients of the final L-BFGS (float32)
    n_val, n_train = d.parts["val"].stop - d.parts["val"].start, d.parts["train"].stop - d.parts["train"].start
    need = max(8.0 * n_val * model_rlo.particles * s.model.hidden, 3 * 4.0 * n_train * s.model.hidden)
    what = f"model.hidden = {s.model.hidden} with {model_rlo.particles} particles on {n_train + n_val} rows"
    limits.check_memory(need, what, "training arrays", "Lower model.hidden or model.rlo.particles")
    log.info("plant model: RLO with %d particles x %d iterations", model_rlo.particles, model_rlo.iterations)
    res = rlo.train(narx_problem(s, d), model_rlo, s.progress, "plant model")
    if res.interrupted:
        _save_partial(out_dir, prov, {"model": res}, {PLANT_MODEL: res.model})
    return res


def fit_polynomial(s: OfflineSettings, d: IdentificationData) -> tuple[rlo.RLOResult, IdentificationData, dict]:
    """`PolyNarx` by forward selection and (extended) least squares (`structure`); the data narrowed to
    the regressors of the lags it kept, and the selection's report. No swarm: no fitness history."""
    t0 = time.perf_counter()
    n_cand = structure.n_candidates(d.X.shape[1], s.model.poly.degree)
    limits.check_memory(3 * 8.0 * (d.parts["train"].stop - d.parts["train"].start) * n_cand,
                        f"model.poly with {n_cand} candidate terms", "candidate matrices",
                        "Lower model.poly.degree, max_u_lag or max_y_lag")  # fmt: skip
    select = crossval.select if s.model.poly.selection == "cv" else structure.select
    try:
        with np.errstate(all="ignore"):  # a diverging candidate's free run saturates; the selection reports it
            model, report, cols = select(d.X, d.Y, d.k, d.parts, d.u, d.y, d.lags, s.model.poly, s.model.S_u,
                                         s.model.S_y)  # fmt: skip
    except ValueError as exc:
        raise ConfigError(f"model.{exc}") from exc
    X = d.X[:, cols]
    d = dataclasses.replace(d, lags=data.Lags(model.u_lags, model.y_lags), X=X,
                            Xs=tensors({p: X[sl] for p, sl in d.parts.items()}))  # fmt: skip
    best = min((v for v in report["val_free_run_nrmse_by_size"] if v is not None), default=math.inf)
    return rlo.RLOResult(model, 1.0 / (best + 0.01), [], [], time.perf_counter() - t0), d, report


def train_controller(problem: rlo.Problem, ctrl_rlo: rlo.RLOSettings, retries: int, progress: bool, model: nn.Module,
                     D_test: torch.Tensor, X_test: torch.Tensor, interrupted: Callable[[rlo.RLOResult], None],
                     loop: LoopCheck | None = None,
                     ) -> tuple[rlo.RLOResult, dict[str, Any], list[dict[str, Any]]]:  # fmt: skip
    """Step 3: the inverse controller by RLO and its structure check (`inverse_structure`, on the test part);
    while the check fails, again from a seed derived from the configured one and the attempt, at most `retries`
    times. The first accepted controller is kept, else the nearest to accepted; also every attempt's check."""
    attempts: list[dict[str, Any]] = []
    kept: tuple[rlo.RLOResult, dict[str, Any]] | None = None
    for attempt in range(retries + 1):
        seed = (
            ctrl_rlo.seed
            if attempt == 0
            else int(np.random.SeedSequence([ctrl_rlo.seed, attempt]).generate_state(1)[0])
        )
        log.info("controller: RLO with %d particles x %d iterations (seed %d)", ctrl_rlo.particles,
                 ctrl_rlo.iterations, seed)  # fmt: skip
        res = rlo.train(problem, dataclasses.replace(ctrl_rlo, seed=seed), progress, "controller")
        if res.interrupted:
            interrupted(res)
        structure = inverse_structure(res.model, model, D_test, X_test, loop) | {"seed": seed}
        attempts.append(structure | {"fit_s": res.fit_s})
        accepted = structure["accepted"]
        log.info("controller: S = %.3f, du/dy = %.4g /V, 1/b0 = %.4g /V%s -> %s", structure["sum_past_u_sensitivity"],
                 structure["du_dy"], 1 / structure["b0"], _loop_text(structure),
                 "accepted" if accepted else "NOT accepted")  # fmt: skip
        if kept is None or _rejection(structure, loop) < _rejection(kept[1], loop):
            kept = res, structure
        if accepted:
            break
        if attempt < retries:
            log.warning("controller: the structure check failed (b0 du/dy = %.3g, S = %.3g%s); training it again "
                        "from another seed (%d of controller.retries = %d)", structure["inverse_gain_ratio"],
                        structure["sum_past_u_sensitivity"], _loop_text(structure), attempt + 1, retries)  # fmt: skip
    assert kept is not None
    return kept[0], kept[1], attempts


def _rejection(structure: dict[str, Any], loop: LoopCheck | None) -> tuple[bool, float, float, float]:
    """How far a controller is from accepted (smaller is nearer): `S >= 1` first, then how far `b0 du/dy`
    lies outside [0.5, 2], then how far the loop's radius lies beyond its bound, then `|log(b0 du/dy)|`.
    (Without a loop failure the order is the medians' alone, as before the loop check.)"""
    ratio, radius = structure["inverse_gain_ratio"], structure["loop_radius"]
    off = abs(math.log(ratio)) if ratio > 0 else math.inf
    beyond = max(0.0, radius - loop.max_radius) if loop is not None and radius is not None else 0.0
    return structure["sum_past_u_sensitivity"] >= 1.0, max(0.0, off - math.log(2.0)), beyond, off


def _loop_text(structure: dict[str, Any]) -> str:
    radius = structure["loop_radius"]
    return "" if radius is None else f", loop radius = {radius:.3f}"


def write_outputs(out_dir: Path, figs: dict[str, Any], results: dict[str, rlo.RLOResult], prov: Provenance,
                  metrics: dict[str, Any], report: dict[str, Any]) -> None:  # fmt: skip
    """metrics.json (first: it survives a full disk), validation.json, figures, TensorBoard (each figure drawn
    once, for its PNG file and TensorBoard)."""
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
            "tb": lambda: tb.write_offline(out_dir / "tb", results, images(), tb.flatten(prov.config), metrics),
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


def train(plant: Plant, reference: Reference, settings: OfflineSettings, out_dir: Path | str,
          provenance: Provenance | None = None) -> OfflineResult:  # fmt: skip
    """Run the offline stage for `plant` and `reference`; checkpoints and outputs go to `out_dir`."""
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
        _save_partial(out_dir, prov, {"model": fit.rlo, "controller": res}, {PLANT_MODEL: model, CONTROLLER: res.model},
                      {"model": fit.metrics, "arx": fit.arx})  # fmt: skip

    res_c, structure, attempts = train_controller(problem, ctrl_rlo, c.retries, s.progress, model, D_test,
                                                  d.Xs["test"], interrupted, loop)  # fmt: skip
    attempts, training = [a | {"training": c.training} for a in attempts], c.training
    if not structure["accepted"] and c.fallback not in (None, c.training):
        log.warning("controller: no %s training passed the structure check; training it %s (controller.fallback)",
                    c.training, c.fallback)  # fmt: skip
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
        "fitness": plots.fitness_figure({"plant model": fit.rlo.history, "controller": res_c.history}),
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
    if fit.rlo.history:  # a network's swarm (the polynomial has none)
        figs["fitness"] = plots.fitness_figure({"plant model": fit.rlo.history})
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


def _save_partial(out_dir: Path, prov: Provenance, results: dict[str, rlo.RLOResult], models: dict[str, nn.Module],
                  metrics: dict[str, Any] | None = None) -> None:  # fmt: skip
    """Ctrl-C: keep what was trained (best so far) in the run folder, never in the cache; then stop."""
    for kind, m in models.items():
        checkpoint.save(out_dir / f"{kind}.pt", kind, m, m.structure(), prov.config, prov.config_hash,
                        {"interrupted": True})  # fmt: skip
    partial = {"interrupted": True, "config_hash": prov.config_hash,
               "finished": [k for k, r in results.items() if not r.interrupted],
               "pso_history": {k: r.history for k, r in results.items()}}  # fmt: skip
    for part, m in (metrics or {}).items():
        partial[part] = {k: v for k, v in m.items() if not k.startswith("_")}
    tb.write_offline(out_dir / "tb", results, {}, tb.flatten(prov.config), None)
    artifacts.write_json(out_dir / "metrics.json", partial)
    log.warning("interrupted: the partial offline stage is in %s (not cached)", out_dir.resolve())
    raise KeyboardInterrupt
