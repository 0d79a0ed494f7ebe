"""The closed loop: `controller.step -> saturate -> plant.step -> record`, on two time grids.

The controller acts every `Ts`; everything is recorded on the reporting grid
`report_dt`, so runs at different controller periods compare sample for
sample. One of the two periods must be an integer multiple of the other: the
plant is stepped at the shorter one (`sim_dt`), the input held in between.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from . import arguments as arg
from .controllers import Controller, Observation
from .plants import Plant
from .plants.guard import ControllerError, Guarded, PlantError, plugin_step, reference_values
from .signals import Reference

log = logging.getLogger(__name__)


def _ratio(a: float, b: float) -> int | None:
    """`a / b` when it is a positive integer (to 1e-9 relative), else None."""
    q = a / b
    n = round(q)
    return n if n >= 1 and abs(q - n) <= 1e-9 * q else None


@dataclass(frozen=True)
class TimeGrid:
    """Controller period, reporting grid and the plant step they imply."""

    Ts: float
    report_dt: float
    duration: float

    def __post_init__(self) -> None:
        for name in ("Ts", "report_dt", "duration"):
            object.__setattr__(self, name, arg.positive(getattr(self, name), name))
        if _ratio(self.report_dt, self.Ts) is None and _ratio(self.Ts, self.report_dt) is None:
            raise ValueError(
                f"report_dt = {self.report_dt:g} and the controller period Ts = {self.Ts:g} must be integer "
                "multiples of one another"
            )
        if self.n_report < 1:
            raise ValueError(f"duration = {self.duration:g} s is shorter than one report_dt = {self.report_dt:g} s")

    @property
    def sim_dt(self) -> float:
        return min(self.Ts, self.report_dt)

    @property
    def ctrl_every(self) -> int:
        """Plant steps per controller period."""
        return _ratio(self.Ts, self.sim_dt) or 1

    @property
    def report_every(self) -> int:
        """Plant steps per reporting sample."""
        return _ratio(self.report_dt, self.sim_dt) or 1

    @property
    def n_report(self) -> int:
        return math.floor(self.duration / self.report_dt + 1e-9)

    @property
    def n_sim(self) -> int:
        return self.n_report * self.report_every


@dataclass
class Trajectory:
    """Everything recorded, on the reporting grid: sample `j` is taken at `t[j] = (j+1) report_dt`.

    `u[j]` is the input held over the plant step that ends at `t[j]` (after
    saturation), `u_raw[j]` what the controller asked for. Samples past
    `n_valid` are NaN (the run stopped early).
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    u_raw: np.ndarray
    x: np.ndarray  # (n, n_states)
    signals: np.ndarray  # (n, n_signals) controller internals
    state_names: tuple[str, ...]
    signal_names: tuple[str, ...]
    #: the output before its measurement noise, where the plant adds noise (`Plant.noise_free_output`)
    y_noise_free: np.ndarray | None = None
    n_valid: int = 0
    steps_completed: int = 0  # controller steps
    diverged: bool = False
    interrupted: bool = False
    plant_failed: bool = False  # a plant's method raised or returned an unusable value (`plants.guard`)
    controller_failed: bool = False  # a plug-in controller's step raised or returned no number
    stop_reason: str | None = None
    wall_s: float = 0.0  # the loop alone

    def arrays(self) -> dict[str, np.ndarray]:
        """Named arrays for saving; one column per state and per internal signal."""
        out = {"t": self.t, "r": self.r, "y": self.y, "u": self.u, "u_raw": self.u_raw, "e": self.r - self.y}
        if self.y_noise_free is not None:
            out["y_noise_free"] = self.y_noise_free
        out |= {f"x_{n}": self.x[:, i] for i, n in enumerate(self.state_names)}
        out |= {f"ctrl_{n}": self.signals[:, i] for i, n in enumerate(self.signal_names)}
        return out


def run(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    grid: TimeGrid,
    u_min: float,
    u_max: float,
    y_bound: float,
    progress: bool = False,
) -> Trajectory:
    """Run the loop for `grid.duration`; stops early on divergence, a plant's fault (`PlantError`) or Ctrl-C,
    keeping what it has."""
    check_parts(plant, controller, reference)
    arg.instance(grid, "grid", TimeGrid, "a TimeGrid")
    u_min, u_max = arg.ordered(u_min, u_max, "u_min", "u_max")
    y_bound = arg.positive(y_bound, "y_bound", finite=False)
    if abs(plant.Ts - grid.sim_dt) > 1e-12 * grid.sim_dt:
        raise ValueError(f"plant.Ts = {plant.Ts:g} must equal the loop's plant step {grid.sim_dt:g}")
    n_rep, n_sim = grid.n_report, grid.n_sim
    ctrl_every, report_every = grid.ctrl_every, grid.report_every
    n_ctrl = -(-n_sim // ctrl_every)
    t_ctrl = np.arange(n_ctrl + 1) * grid.Ts
    r_at_ctrl = reference_values(reference, t_ctrl).tolist()
    t_ctrl = t_ctrl.tolist()  # r(t_k); the target of step k is r(t_{k+1})
    t_rep = (np.arange(n_rep) + 1) * grid.report_dt
    nan = np.full(n_rep, np.nan)
    traj = Trajectory(
        t=t_rep,
        r=reference_values(reference, t_rep),
        y=nan.copy(),
        u=nan.copy(),
        u_raw=nan.copy(),
        x=np.full((n_rep, len(plant.state_names)), np.nan),
        signals=np.full((n_rep, len(controller.signal_names)), np.nan),
        state_names=plant.state_names,
        signal_names=controller.signal_names,
        y_noise_free=nan.copy() if plant.noise_std else None,
    )

    plant, control = Guarded(plant), plugin_step(controller)
    record_x = bool(plant.state_names)  # a plant that names no states records none
    x: tuple[float, ...] = ()
    controller.reset()
    u = u_raw = 0.0
    i = k = j = 0
    bar = tqdm(total=n_sim, disable=None if progress else True, unit="step", mininterval=0.5, leave=False)
    t0 = time.perf_counter()
    try:
        y = plant.reset()
        x = plant.state
        for i in range(n_sim):
            if i % ctrl_every == 0:
                k = i // ctrl_every
                obs = Observation(k, t_ctrl[k], r_at_ctrl[k + 1], r_at_ctrl[k], y, x, u)
                u_raw = control(obs)
                if not math.isfinite(u_raw):
                    traj.stop_reason = f"non-finite control u = {u_raw} at step {k} (t = {t_ctrl[k]:.6g} s)"
                    break
                u = min(max(u_raw, u_min), u_max)
                traj.steps_completed = k + 1
            y = plant.step(u)
            if (i + 1) % ctrl_every == 0 or (i + 1) % report_every == 0:  # the state is read once per step
                x = plant.state
            if (i + 1) % report_every == 0:
                j = (i + 1) // report_every - 1
                traj.y[j], traj.u[j], traj.u_raw[j] = y, u, u_raw
                if traj.y_noise_free is not None:
                    y_true = plant.noise_free_output
                    traj.y_noise_free[j] = np.nan if y_true is None else y_true
                if record_x:
                    traj.x[j] = x
                traj.signals[j] = controller.signals()
                traj.n_valid = j + 1
            if not abs(y) <= y_bound:
                traj.stop_reason = (
                    f"output y = {y:.6g} beyond y_bound = {y_bound:g} at step {k} (t = {(i + 1) * grid.sim_dt:.6g} s)"
                )
                break
            if i % 2000 == 1999:
                bar.update(2000)
    except (PlantError, ControllerError) as exc:
        traj.plant_failed, traj.controller_failed = isinstance(exc, PlantError), isinstance(exc, ControllerError)
        traj.steps_completed = i // ctrl_every  # the controller steps whose plant steps all ended
        traj.stop_reason = f"{exc} at step {k} (t = {i * grid.sim_dt:.6g} s)"
    except KeyboardInterrupt:
        traj.interrupted = True
        traj.stop_reason = f"interrupted at step {k} (t = {k * grid.Ts:.6g} s)"
    finally:
        traj.wall_s = time.perf_counter() - t0
        bar.close()
    failed = traj.plant_failed or traj.controller_failed
    traj.diverged = traj.stop_reason is not None and not (traj.interrupted or failed)
    if traj.stop_reason and not failed:  # a plant's fault is reported by the caller, with the results
        log.warning("run stopped: %s", traj.stop_reason)
    return traj


def check_parts(plant: Plant, controller: Controller, reference: Reference) -> None:
    """The loop's three parts are of their kinds (a `TypeError` naming the one that is not)."""
    arg.instance(plant, "plant", Plant, "a Plant (BuckConverter, HeatedTank or a subclass of narmax_ctrl.Plant)")
    arg.instance(controller, "controller", Controller, "a Controller (a subclass of narmax_ctrl.Controller)")
    arg.instance(reference, "reference", Reference, "a Reference (Sine, Step, Tabulated or a subclass)")


def simulate(plant: Plant, controller: Controller, reference: Reference, duration: float,
             u_bounds: tuple[float, float] = (-1.0, 1.0), report_dt: float | None = None, y_bound: float = 500.0,
             progress: bool = False) -> Trajectory:  # fmt: skip
    """`run` on the grid of the controller's period (reported every `report_dt`, default that period);
    the plant must be stepped at `min(controller.Ts, report_dt)`. `y_bound`: the run stops, diverged, where
    `|y|` exceeds it (inf: never)."""
    check_parts(plant, controller, reference)
    u_bounds = arg.bounds(u_bounds, "u_bounds")
    duration = arg.positive(duration, "duration")
    report_dt = None if report_dt is None else arg.positive(report_dt, "report_dt")
    y_bound = arg.positive(y_bound, "y_bound", finite=False)
    progress = arg.flag(progress, "progress")
    grid = TimeGrid(controller.Ts, report_dt if report_dt is not None else controller.Ts, duration)
    return run(plant, controller, reference, grid, u_bounds[0], u_bounds[1], y_bound, progress)
