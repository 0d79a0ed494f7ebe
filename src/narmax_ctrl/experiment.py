"""`run-online` without Hydra: config -> plant, controller, reference -> loop -> results.

Builders turn config dataclasses into objects; a component's own range check
(a `ValueError` from its constructor) becomes a `ConfigError` naming the key.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__, artifacts, closed_loop, plots, tb
from .config import (
    BuckCfg,
    Case1Cfg,
    Case2Cfg,
    Case3Cfg,
    CaseCfg,
    ConfigError,
    OracleCfg,
    PICfg,
    PlantCfg,
    ReferenceCfg,
    RunOnlineConfig,
    ScenarioCfg,
    TankCfg,
    TrainOfflineConfig,
    resolve,
    validate,
)
from .controllers import Controller, DiscretePI, QuasiStaticInverse, SingleNeuron, TSFuzzyIntegral
from .metrics import tracking_metrics
from .plants import BuckConverter, BuckParams, HeatedTank, Plant
from .signals import Reference, Sine, Step, Tabulated

log = logging.getLogger(__name__)


def _as_config_error(group: str, exc: Exception) -> ConfigError:
    return ConfigError(f"{group}.{exc}")


def make_plant(cfg: PlantCfg, Ts: float, seed: int, scenario: ScenarioCfg | None = None) -> Plant:
    """The plant named by `cfg`, stepped every `Ts`, with the scenario's online-only changes when given."""
    if isinstance(cfg, TankCfg):
        if scenario is not None and (scenario.load_step or scenario.vin_step):
            raise ConfigError("scenario.load_step / scenario.vin_step change the buck converter's load and supply; "
                              f"plant={cfg.name} has neither (set them to null)")  # fmt: skip
        try:
            return HeatedTank(Ts, tau=cfg.tau, K=cfg.K, T_a=cfg.T_a, c=cfg.c, delay=cfg.delay,
                              history_dt=cfg.history_dt, noise_std=cfg.noise_std, seed=seed)  # fmt: skip
        except ValueError as exc:
            raise _as_config_error("plant", exc) from exc
    if not isinstance(cfg, BuckCfg):
        raise ConfigError(f"plant.name: unknown plant {cfg.name!r}")
    params = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(BuckParams)}
    try:
        return BuckConverter(
            Ts,
            integrator=cfg.integrator,
            uncertainty=cfg.uncertainty,
            delay=cfg.delay,
            noise_std=cfg.noise_std,
            seed=seed,
            history_dt=cfg.history_dt,
            delay_rtol=cfg.delay_rtol,
            x0=cfg.x0,
            load_step=scenario.load_step if scenario else None,
            vin_step=scenario.vin_step if scenario else None,
            **params,
        )
    except ValueError as exc:
        raise _as_config_error("plant", exc) from exc


def make_controller(
    cfg: CaseCfg,
    Ts: float,
    u_bounds: tuple[float, float] = (-1.0, 1.0),
    plant: Plant | None = None,
    reference: Reference | None = None,
) -> Controller:
    """The controller of the chosen case, acting every `Ts` (the oracle also needs the plant and reference)."""
    try:
        if isinstance(cfg, Case1Cfg):
            return TSFuzzyIntegral(
                Ts, K1=cfg.K1, K2=cfg.K2, premise=cfg.premise, premise_lo=cfg.premise_lo, premise_hi=cfg.premise_hi
            )
        if isinstance(cfg, Case2Cfg):
            return SingleNeuron(Ts, cfg.eta, cfg.P2, cfg.a0, cfg.b0, cfg.phi0)
        if isinstance(cfg, PICfg):
            return DiscretePI(Ts, cfg.Kp, cfg.Ki, u_bounds)
        if isinstance(cfg, OracleCfg):
            if not isinstance(plant, BuckConverter) or reference is None:
                raise ConfigError("case=oracle needs the buck converter plant (it inverts its known equations)")
            return QuasiStaticInverse(Ts, plant, reference)
    except ValueError as exc:
        raise _as_config_error("case", exc) from exc
    raise ConfigError(f"case.name: unknown case {cfg.name!r}")


def offline_config(cfg: RunOnlineConfig, Ts: float) -> TrainOfflineConfig:
    """The offline stage a Case 3 run starts from: identified at the controller's own period."""
    scenario = dataclasses.replace(cfg.scenario, load_step=None, vin_step=None)  # changes the data never see
    return TrainOfflineConfig(
        plant=dataclasses.replace(cfg.plant, Ts=Ts), scenario=scenario, excitation=cfg.excitation, data=cfg.data,
        model=cfg.model, controller=cfg.controller, seed=cfg.seed, cache_dir=cfg.cache_dir, progress=cfg.log.progress,
    )  # fmt: skip


def make_case3(cfg: RunOnlineConfig, Ts: float, out_dir: Path) -> Controller:
    """Case 3 around the cached offline stage (trained first when absent)."""
    from .offline import load_checkpoints, load_or_train
    from .online import AdaptivePredictive, Case3Settings

    c: Case3Cfg = cfg.case  # type: ignore[assignment]
    names = {f.name for f in dataclasses.fields(Case3Settings)}
    try:
        settings = Case3Settings(**{k: getattr(c, k) for k in names if k != "b0_band"}, b0_band=tuple(c.b0_band))
        settings.check()
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"case.{exc}") from exc
    ocfg = offline_config(cfg, Ts)
    if cfg.offline_dir:
        off = load_checkpoints(ocfg, Path(cfg.offline_dir))
        log.info("offline stage: checkpoints from %s", off.cache_dir)
    else:
        off = load_or_train(ocfg, out_dir / "offline")
    rmse = off.metrics["model"]["one_step_rmse"]
    b0 = off.metrics["controller_structure"]["b0"]
    u_bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    return AdaptivePredictive(Ts, off.model, off.controller, settings, u_bounds, rmse, b0)


def make_reference(cfg: ReferenceCfg) -> Reference:
    key = "scenario.reference"
    if cfg.kind == "sine":
        return Sine(cfg.amplitude, cfg.omega, cfg.offset, cfg.phase)
    if cfg.kind == "step":
        return Step(cfg.step_initial, cfg.step_final, cfg.step_time)
    try:
        if cfg.kind == "table":
            return Tabulated(cfg.table_t, cfg.table_r)
        if cfg.kind == "file":
            if not cfg.file:
                raise ValueError("kind=file needs scenario.reference.file, a CSV path with columns t, r")
            return Tabulated.from_csv(cfg.file)
    except (ValueError, OSError) as exc:
        raise ConfigError(f"{key}: {exc}") from exc
    raise ConfigError(f"{key}.kind must be one of ('sine', 'step', 'table', 'file') (got {cfg.kind!r})")


def check_sampling(Ts: float, reference: Reference, key: str) -> None:
    """A controller period longer than a quarter of the reference's period cannot follow it."""
    if reference.period is not None and Ts > reference.period / 4:
        raise ConfigError(
            f"{key} = {Ts:g} s is longer than a quarter of the reference period ({reference.period:.4g} s): "
            "the controller would see fewer than 4 samples per period"
        )


def check_reachable(plant: Plant, reference: Reference, u_bounds: tuple[float, float], duration: float,
                    dt: float) -> None:  # fmt: skip
    """Refuse, before any work, a reference whose steady-state inputs lie outside the input bounds."""
    try:
        t = np.arange(1, round(min(duration, reference.period or duration) / dt) + 1) * dt
        need = np.asarray(plant.steady_input(reference(t)), dtype=float)
    except NotImplementedError:
        return  # a plant without a steady-state inverse: nothing to check against
    lo, hi = u_bounds
    bad = (need < lo - 1e-9) | (need > hi + 1e-9) | ~np.isfinite(need)
    if bad.any():
        r = reference(t)
        raise ConfigError(
            f"scenario: the reference is out of reach: it needs u from {np.nanmin(need):.3f} to {np.nanmax(need):.3f} "
            f"at steady state, but u is bounded to [{lo:g}, {hi:g}]; the samples from r = {r[bad].min():.3g} to "
            f"{r[bad].max():.3g} V cannot be held. Use a reachable reference (scenario=physical) or widen "
            "scenario.u_min / scenario.u_max"
        )


#: recorded columns per reporting sample, an upper bound (t, r, y, u, u_raw, e, the states, the signals)
TRAJECTORY_COLUMNS = 40
#: a run may use at most this share of the machine's memory for its trajectory
MEMORY_SHARE = 0.5
#: plant steps above which a run is announced with its expected duration
LONG_RUN_STEPS = 5_000_000


def machine_memory() -> float:
    """Physical memory of this machine [bytes] (inf where the OS does not tell)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def check_size(grid: closed_loop.TimeGrid) -> None:
    """Refuse, before any work, a run whose trajectory cannot fit in memory; announce a long one."""
    need = grid.n_report * TRAJECTORY_COLUMNS * 8.0
    have = machine_memory()
    if need > MEMORY_SHARE * have:
        raise ConfigError(
            f"duration = {grid.duration:g} s on a report_dt = {grid.report_dt:g} s grid is {grid.n_report:.3g} "
            f"samples, about {need / 2**30:.3g} GiB of trajectory; this machine has {have / 2**30:.3g} GiB. "
            "Shorten duration or coarsen report_dt"
        )
    steps = grid.duration / grid.sim_dt
    if steps > LONG_RUN_STEPS:
        log.warning("a long run: %.3g plant steps, %.3g GiB of trajectory", steps, need / 2**30)


def run_online(cfg: RunOnlineConfig, out_dir: Path) -> dict[str, Any]:
    """Run one closed-loop experiment and write its results into `out_dir`; returns the metrics."""
    validate(cfg)
    cfg = resolve(cfg)
    Ts = cfg.case.Ts if cfg.case.Ts is not None else cfg.plant.Ts
    try:
        grid = closed_loop.TimeGrid(Ts, cfg.report_dt, cfg.duration)
    except ValueError as exc:
        raise ConfigError(f"report_dt: {exc}") from exc
    check_size(grid)
    reference = make_reference(cfg.scenario.reference)
    if isinstance(reference, Tabulated) and reference.t[-1] < cfg.duration:
        log.warning("scenario.reference: the table ends at %g s, before the end of the run (%g s); it is held at its "
                    "last value, %g", reference.t[-1], cfg.duration, reference.r[-1])  # fmt: skip
    plant = make_plant(cfg.plant, grid.sim_dt, cfg.seed, cfg.scenario)
    u_bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    check_sampling(Ts, reference, "case.Ts" if cfg.case.Ts is not None else "plant.Ts")
    whole = cfg.duration / cfg.report_dt
    if abs(whole - round(whole)) > 1e-6 * max(1.0, whole):
        raise ConfigError(f"duration must be a whole number of report_dt = {cfg.report_dt:g} s (got {cfg.duration:g})")
    check_reachable(plant, reference, u_bounds, cfg.duration, cfg.report_dt)
    artifacts.check_writable(out_dir)
    if cfg.online.backend not in ("python", "c"):
        raise ConfigError(f"online.backend must be 'python' or 'c' (got {cfg.online.backend!r})")
    if isinstance(cfg.case, Case3Cfg):
        controller = make_case3(cfg, Ts, out_dir)
        if cfg.online.backend == "c":
            from .export_c import CStep

            try:
                controller = CStep(controller, cfg.online.c_dtype, build_dir=Path(cfg.cache_dir) / "c")
            except (ValueError, RuntimeError) as exc:
                raise ConfigError(f"online.backend=c: {exc}") from exc
    elif cfg.online.backend == "c":
        raise ConfigError("online.backend=c exports Case 3 only (case=case3)")
    else:
        controller = make_controller(cfg.case, Ts, u_bounds, plant, reference)
    settle = cfg.settle_s if cfg.settle_s is not None else (reference.period or 0.0)

    log.info(
        "%s on %s (%s scenario): Ts = %g s, report_dt = %g s, %g s simulated",
        cfg.case.name,
        cfg.plant.name,
        cfg.scenario.name,
        Ts,
        cfg.report_dt,
        cfg.duration,
    )
    traj = closed_loop.run(
        plant, controller, reference, grid, cfg.scenario.u_min, cfg.scenario.u_max, cfg.y_bound, cfg.log.progress
    )
    simulated = min(traj.steps_completed * Ts, cfg.duration)
    metrics: dict[str, Any] = {
        "case": cfg.case.name,
        "scenario": cfg.scenario.name,
        "plant": cfg.plant.name,
        "Ts": Ts,
        "report_dt": cfg.report_dt,
        "duration_s": cfg.duration,
        "n_steps": traj.n_valid,
        **tracking_metrics(traj, settle, cfg.scenario.u_min, cfg.scenario.u_max),
        "settle_s": settle,
        "wall_s": traj.wall_s,
        "realtime_factor": simulated / traj.wall_s if traj.wall_s > 0 else None,
        "diverged": traj.diverged,
        "interrupted": traj.interrupted,
        "stop_reason": traj.stop_reason,
        "steps_completed": traj.steps_completed,
        "backend": cfg.online.backend,
        "controller": controller.summary(),
        "seed": cfg.seed,
        "version": __version__,
    }
    write_results(out_dir, cfg, traj, metrics)
    return metrics


def write_results(out_dir: Path, cfg: RunOnlineConfig, traj: closed_loop.Trajectory, metrics: dict[str, Any]) -> None:
    """metrics.json, trajectory.npz, the figure, and TensorBoard events."""
    artifacts.write_npz(out_dir / "trajectory.npz", traj.arrays())
    figures = {}
    if cfg.log.figures or cfg.log.tensorboard:
        title = f"{cfg.case.name}, {cfg.scenario.name} scenario, Ts = {metrics['Ts']:g} s"
        if metrics["sum_abs_e"] is not None:
            title += f": sum|e| = {metrics['sum_abs_e']:.4g}"
        figures["response"] = plots.response_figure(traj, title)
    if cfg.log.figures:
        (out_dir / "figures").mkdir(exist_ok=True)
        figures["response"].savefig(out_dir / "figures" / "response.png", dpi=120)
    if cfg.log.tensorboard:
        tb.write_run(out_dir / "tb", traj, metrics, tb.flatten(cfg), figures, cfg.log.tb_every)
    for fig in figures.values():
        plots.close(fig)
    artifacts.write_json(out_dir / "metrics.json", metrics)  # last: its presence marks a finished write
