"""`run-online` and `export-c` without Hydra: configuration -> objects (`build`) -> loop -> results.

Case 3 starts from its offline stage (`offline.cache`: the cached checkpoints of the configuration's
hash, trained first when absent); the other cases are built directly.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np

from . import artifacts, build, closed_loop, export_c, limits, plots, tb
from ._version import __version__
from .config import (
    Case3Cfg,
    ConfigError,
    ExportConfig,
    ProgressCfg,
    RunOnlineConfig,
    TrainOfflineConfig,
    controller_period,
    resolve,
    validate,
)
from .config.nodes import period_key
from .controllers import Controller
from .metrics import tracking_metrics
from .offline import load_checkpoints, load_or_train
from .online import AdaptivePredictive
from .plants import Plant
from .plants.guard import Guarded, reference_values
from .signals import Reference, Tabulated

log = logging.getLogger(__name__)


def offline_config(cfg: RunOnlineConfig) -> TrainOfflineConfig:
    """The offline stage a Case 3 run starts from: its `offline:` node and seed, identified at the controller's
    period on the plant without the scenario's online-only changes."""
    scenario = dataclasses.replace(cfg.scenario, load_step=None, vin_step=None)  # changes the data never see
    plant = dataclasses.replace(cfg.plant, Ts=controller_period(cfg))
    return TrainOfflineConfig(plant=plant, scenario=scenario, seed=cfg.seed, offline=cfg.offline,
                              log=ProgressCfg(progress=cfg.log.progress))  # fmt: skip


def case3(cfg: RunOnlineConfig, out_dir: Path, warn_unaccepted: bool = True) -> AdaptivePredictive:
    """Case 3 at the controller's period around the offline stage: from `offline_dir`, or the cache (trained first
    when absent); a warning when its controller failed the structure check (unless the caller refuses it
    instead)."""
    cfg = resolve(cfg)
    if cfg.offline.data.path:
        raise ConfigError("offline.data.path identifies a plant model from a measured record; Case 3 also needs the "
                          "inverse controller, trained on a simulated plant: leave offline.data.path null for "
                          "run-online")  # fmt: skip
    settings = build.case3_settings(cfg.case)
    ocfg = offline_config(cfg)
    if cfg.offline_dir:
        off = load_checkpoints(ocfg, Path(cfg.offline_dir))
        log.info("offline stage: checkpoints from %s", off.cache_dir)
    else:
        off = load_or_train(ocfg, out_dir / "offline")
    bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    ctrl = AdaptivePredictive.from_offline(off, settings, bounds, controller_period(cfg))
    if settings.jump_hold is None:
        log.info("case.jump_hold: %.4g s after a reference jump (the longest delay of the model's echo)",
                 ctrl.s.jump_hold)  # fmt: skip
    if warn_unaccepted and not ctrl.structure_check.get("accepted", True):
        log.warning("%s: Case 3 runs on it but may track poorly or diverge. Retrain it (another seed, "
                    "offline.controller.training=...)", unaccepted(ctrl.structure_check))  # fmt: skip
    return ctrl


def unaccepted(structure: dict[str, Any]) -> str:
    """What a failed structure check of the offline controller found (`offline.evaluation.inverse_structure`)."""
    radius = structure.get("loop_radius")  # absent where the stage's metrics hold no loop check
    loop = "" if radius is None else f", frozen loop radius = {radius:.3f}"
    return (f"the offline controller failed its structure check (S = {structure['sum_past_u_sensitivity']:.3f}, "
            f"b0 du/dy = {structure['inverse_gain_ratio']:.3f}{loop}; docs/interpretation.md)")  # fmt: skip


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
    t = np.arange(1, round(min(duration, reference.period or duration) / dt) + 1) * dt
    r = reference_values(reference, t)  # a plug-in reference's fault: one line
    try:
        with np.errstate(all="ignore"):  # a reference far out of range overflows: refused below, not warned
            need = np.asarray(Guarded(plant).steady_input(r), dtype=float)
    except NotImplementedError:
        return  # a plant without a steady-state inverse: nothing to check against
    lo, hi = u_bounds
    bad = (need < lo - 1e-9) | (need > hi + 1e-9) | ~np.isfinite(need)
    if bad.any():
        raise ConfigError(
            f"scenario: the reference is out of reach: it needs u from {np.nanmin(need):.3f} to {np.nanmax(need):.3f} "
            f"at steady state, but u is bounded to [{lo:g}, {hi:g}]; the samples from r = {r[bad].min():.3g} to "
            f"{r[bad].max():.3g} V cannot be held. Use a reachable reference (scenario=physical) or widen "
            "scenario.u_min / scenario.u_max"
        )


#: recorded columns per reporting sample, an upper bound (t, r, y, u, u_raw, e, the states, the signals)
TRAJECTORY_COLUMNS = 40
#: bytes the loop keeps per controller step, an upper bound (its times and references, as arrays and lists)
CONTROL_STEP_BYTES = 96
#: plant steps above which a run is announced with its expected duration
LONG_RUN_STEPS = 5_000_000


def check_size(grid: closed_loop.TimeGrid, ts_key: str) -> None:
    """Refuse, before any work, a run whose trajectory or per-step arrays (period `ts_key`) cannot fit in memory."""
    need = grid.n_report * TRAJECTORY_COLUMNS * 8.0
    what = f"duration = {grid.duration:g} s on a report_dt = {grid.report_dt:g} s grid is {grid.n_report:.3g} samples"
    limits.check_memory(need, what, "trajectory", "Shorten duration or coarsen report_dt")
    steps = grid.duration / grid.Ts  # a float: a period of 1e-300 s would overflow an index
    what = f"duration = {grid.duration:g} s at {ts_key} = {grid.Ts:g} s is {steps:.3g} controller steps"
    limits.check_memory(steps * CONTROL_STEP_BYTES, what, "per-step arrays", f"Shorten duration or lengthen {ts_key}")


def announce(grid: closed_loop.TimeGrid) -> None:
    """A warning with the size of a long run."""
    steps = grid.duration / grid.sim_dt
    if steps > LONG_RUN_STEPS:
        need = grid.n_report * TRAJECTORY_COLUMNS * 8.0
        log.warning("a long run: %.3g plant steps, %.3g GiB of trajectory", steps, need / 2**30)


def sim_plant(cfg: RunOnlineConfig, grid: closed_loop.TimeGrid) -> Plant:
    """The plant stepped every `grid.sim_dt`; a refused step names the key it comes from."""
    try:
        return build.plant(cfg.plant, grid.sim_dt, cfg.seed, cfg.scenario)
    except ConfigError as exc:
        key = "plant.Ts" if grid.sim_dt == cfg.plant.Ts else "case.Ts" if grid.sim_dt == grid.Ts else "report_dt"
        if key == "plant.Ts" or not str(exc).startswith("plant.Ts"):
            raise
        raise ConfigError(f"{key} (the plant's step){str(exc).removeprefix('plant.Ts')}") from exc


def online_controller(cfg: RunOnlineConfig, out_dir: Path) -> tuple[Controller, str]:
    """Case 3 with the step `online.backend` asks for: `c` the exported C step (compiled once into
    `<offline.cache_dir>/c`; from `offline_dir`, into a temporary folder: such a run leaves the cache untouched),
    `python` the reference step, `auto` the C step where a compiler is on PATH and the Python step otherwise
    (or, with a warning, when the build fails). Returns the step and its backend's name."""
    ctrl = case3(cfg, out_dir)
    backend = cfg.online.backend
    if backend == "auto":
        backend = "c" if export_c.compiler() is not None else "python"
        log.info("online.backend=auto: the %s step", "compiled C" if backend == "c" else "Python (no C compiler)")
    if backend == "python":
        return ctrl, backend
    try:
        build_dir = None if cfg.offline_dir else Path(cfg.offline.cache_dir) / "c"
        return export_c.CStep(ctrl, cfg.online.c_dtype, build_dir=build_dir), backend
    except (ValueError, RuntimeError, OSError) as exc:
        if cfg.online.backend == "c":
            raise ConfigError(f"online.backend=c: {exc}") from exc
        log.warning("online.backend=auto: the C step failed to build, running the Python step: %s", exc)
        return ctrl, "python"


def run_online(cfg: RunOnlineConfig, out_dir: Path) -> dict[str, Any]:
    """Run one closed-loop experiment and write its results into `out_dir`; returns the metrics."""
    validate(cfg)
    cfg = resolve(cfg)
    Ts = controller_period(cfg)
    try:
        grid = closed_loop.TimeGrid(Ts, cfg.report_dt, cfg.duration)
    except ValueError as exc:
        raise ConfigError(f"report_dt: {exc}") from exc
    check_size(grid, period_key(cfg))
    reference = build.reference(cfg.scenario.reference)
    if isinstance(reference, Tabulated) and reference.t[-1] < cfg.duration:
        log.warning("scenario.reference: the table ends at %g s, before the end of the run (%g s); it is held at its "
                    "last value, %g", reference.t[-1], cfg.duration, reference.r[-1])  # fmt: skip
    plant = sim_plant(cfg, grid)
    u_bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    check_sampling(Ts, reference, period_key(cfg))
    whole = cfg.duration / cfg.report_dt
    if abs(whole - round(whole)) > 1e-6 * max(1.0, whole):
        raise ConfigError(f"duration must be a whole number of report_dt = {cfg.report_dt:g} s (got {cfg.duration:g})")
    check_reachable(plant, reference, u_bounds, cfg.duration, cfg.report_dt)
    artifacts.check_writable(out_dir)
    controller: Controller
    if isinstance(cfg.case, Case3Cfg):
        controller, backend = online_controller(cfg, out_dir)
    else:
        controller, backend = build.controller(cfg.case, Ts, u_bounds, plant, reference), "python"
    settle = cfg.settle_s if cfg.settle_s is not None else (reference.period or 0.0)
    if settle >= cfg.duration:  # settle_s itself is refused below duration; this is its default
        log.warning("settle_s is null, which skips the reference period (%.4g s), but duration = %g s is not "
                    "longer: rms_e and max_abs_e_after_first_period will be n/a; set settle_s below duration "
                    "(settle_s=0 keeps every sample) or lengthen duration", settle, cfg.duration)  # fmt: skip

    log.info(
        "%s on %s (%s scenario): Ts = %g s, report_dt = %g s, %g s simulated",
        cfg.case.name,
        cfg.plant.name,
        cfg.scenario.name,
        Ts,
        cfg.report_dt,
        cfg.duration,
    )
    announce(grid)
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
        **noise_free_metrics(traj, settle),
        "settle_s": settle,
        "wall_s": traj.wall_s,
        "realtime_factor": simulated / traj.wall_s if traj.wall_s > 0 else None,
        "diverged": traj.diverged,
        "interrupted": traj.interrupted,
        "plant_failed": traj.plant_failed,
        "controller_failed": traj.controller_failed,
        "stop_reason": traj.stop_reason,
        "steps_completed": traj.steps_completed,
        "backend": backend,  # the step that ran (online.backend=auto chooses)
        **({"c_dtype": cfg.online.c_dtype} if backend == "c" else {}),
        "controller": controller.summary(),
        "seed": cfg.seed,
        "version": __version__,
    }
    write_results(out_dir, cfg, traj, metrics)
    if traj.plant_failed or traj.controller_failed:
        log.error("run stopped: %s; the %d samples before it are in %s", traj.stop_reason, traj.n_valid, out_dir)
    return metrics


def write_results(out_dir: Path, cfg: RunOnlineConfig, traj: closed_loop.Trajectory, metrics: dict[str, Any]) -> None:
    """metrics.json (first: it survives a full disk), trajectory.npz, the figure, and TensorBoard events."""
    figures = {}
    if cfg.log.figures or cfg.log.tensorboard:
        title = f"{cfg.case.name}, {cfg.scenario.name} scenario, Ts = {metrics['Ts']:g} s"
        if metrics["sum_abs_e"] is not None:
            title += f": sum|e| = {metrics['sum_abs_e']:.4g}"
        figures["response"] = plots.response_figure(traj, title)

    def figure() -> None:
        (out_dir / "figures").mkdir(exist_ok=True)
        figures["response"].savefig(out_dir / "figures" / "response.png", dpi=120)

    writers = {"trajectory.npz": lambda: artifacts.write_npz(out_dir / "trajectory.npz", traj.arrays())}
    if cfg.log.figures:
        writers["figures"] = figure
    if cfg.log.tensorboard:
        writers["tb"] = lambda: tb.write_run(out_dir / "tb", traj, metrics, tb.flatten(cfg), figures, cfg.log.tb_every)
    try:
        artifacts.write_outputs(out_dir, metrics, writers)
    finally:
        for fig in figures.values():
            plots.close(fig)


def export(cfg: ExportConfig, out_dir: Path, run_dir: Path | None = None) -> dict:
    """`export-c` without Hydra: the Case 3 controller of `cfg` (offline stage from the cache) as C files in
    `out_dir`; an offline stage trained first goes to `run_dir` (the command's run folder), never among the
    firmware files. A controller that failed its structure check is refused unless `export.allow_unaccepted`."""
    validate(cfg)
    cfg = resolve(cfg)
    if not isinstance(cfg.case, Case3Cfg):
        raise ConfigError("export-c exports Case 3 (case=case3)")
    try:
        artifacts.check_writable(out_dir)
    except OSError as exc:
        raise ConfigError(f"export.out_dir: {exc}" if cfg.export.out_dir else str(exc)) from exc
    ctrl = case3(cfg, run_dir or out_dir, warn_unaccepted=cfg.export.allow_unaccepted)
    structure = ctrl.structure_check
    if not structure.get("accepted", True) and not cfg.export.allow_unaccepted:
        raise ConfigError(f"export-c: {unaccepted(structure)}: not exported. Retrain it (another seed, "
                          "offline.controller.training=...) or export anyway with "
                          "export.allow_unaccepted=true")  # fmt: skip
    report = export_c.export(ctrl, out_dir, cfg.export.dtype)
    artifacts.write_json(out_dir / "export.json", report)
    return report


def noise_free_metrics(traj: closed_loop.Trajectory, settle: float | None) -> dict[str, float | None]:
    """Where the plant adds measurement noise: `sum_abs_e` and `rms_e` of its output before the noise (what the
    loop achieves, not what the sensor shows); nothing otherwise."""
    if traj.y_noise_free is None:
        return {}
    m = tracking_metrics(dataclasses.replace(traj, y=traj.y_noise_free), settle)
    return {"sum_abs_e_noise_free": m["sum_abs_e"], "rms_e_noise_free": m["rms_e"]}
