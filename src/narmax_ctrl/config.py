"""Typed configuration schemas (Hydra structured configs) and their range checks.

The YAML files under `configs/` fill these dataclasses; a mistyped key or a
wrong type is rejected by Hydra while composing, and `validate` rejects
out-of-range values with one line that names the key. Library code receives
the dataclass instances (`OmegaConf.to_object`), never an OmegaConf node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any

from omegaconf import MISSING

from .controllers.case1 import PAPER_K1, PAPER_K2
from .online.settings import Case3Settings
from .plants.buck import BuckParams


class ConfigError(ValueError):
    """A configuration value is out of its allowed range."""


def _require(ok: bool, key: str, rule: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{key} must be {rule} (got {value!r})")


# -- plant --------------------------------------------------------------------------
@dataclass
class PlantCfg:
    name: str = MISSING
    #: sampling period every case uses unless `case.Ts` overrides it [s]
    Ts: float = 1e-4


@dataclass
class BuckCfg(PlantCfg):
    """`narmax_ctrl.plants.BuckConverter`; circuit values from Section 2 of the paper."""

    name: str = "buck"
    integrator: str = "zoh"  # zoh | solve_ivp
    uncertainty: bool = True  # Delta(t) on the load
    delay: bool = True  # the zeta v_o(t - tau) term
    noise_std: float = 0.0  # measurement noise on v_o [V]
    x0: list[float] = field(default_factory=lambda: [0.0, 0.0])
    #: spacing of the plant's internal output history (accuracy of the delayed term)
    history_dt: float = 2.5e-5
    delay_rtol: float = 1e-9
    L: float = BuckParams.L
    C: float = BuckParams.C
    R_nom: float = BuckParams.R_nom
    R_L: float = BuckParams.R_L
    R_C: float = BuckParams.R_C
    R_M: float = BuckParams.R_M
    V_in: float = BuckParams.V_in
    V_D: float = BuckParams.V_D
    delta_amp: float = BuckParams.delta_amp
    delta_period: float = BuckParams.delta_period
    zeta: float = BuckParams.zeta
    tau0: float = BuckParams.tau0
    tau_omega: float = BuckParams.tau_omega


@dataclass
class TankCfg(PlantCfg):
    """`narmax_ctrl.plants.HeatedTank`: the example of a second plant (heated tank, transport delay)."""

    name: str = "tank"
    Ts: float = 2.0
    tau: float = 60.0  # thermal time constant [s]
    K: float = 50.0  # temperature rise at full power [K]
    T_a: float = 20.0  # ambient [degC]
    c: float = 0.8  # heater nonlinearity
    delay: float = 1.0  # transport delay [s] (below Ts: u_k must reach y_k for a one-step inverse)
    history_dt: float = 0.1
    noise_std: float = 0.0


# -- scenario ----------------------------------------------------------------------
@dataclass
class ReferenceCfg:
    kind: str = "sine"  # sine | step | table | file
    amplitude: float = 12.0
    omega: float = 30.0
    offset: float = 0.0
    phase: float = 0.0
    step_initial: float = 0.0
    step_final: float = 12.0
    step_time: float = 0.0
    table_t: list[float] = field(default_factory=list)
    table_r: list[float] = field(default_factory=list)
    file: str | None = None  # CSV with columns t, r


@dataclass
class ScenarioCfg:
    name: str = "paper"
    u_min: float = -1.0
    u_max: float = 1.0
    reference: ReferenceCfg = field(default_factory=ReferenceCfg)
    #: the run's defaults for this scenario (run-online's duration and report_dt override them)
    duration: float = 1.0
    report_dt: float = 1e-4
    #: plant changes the offline data never saw, applied online only: [time, new value] or null
    load_step: list[float] | None = None  # load R_nom -> value [Ohm]
    vin_step: list[float] | None = None  # supply V_in -> value [V]


# -- cases ---------------------------------------------------------------------------
@dataclass
class CaseCfg:
    name: str = MISSING
    #: controller period [s]; None means `plant.Ts`
    Ts: float | None = None


@dataclass
class Case1Cfg(CaseCfg):
    """Eq. (38): two-rule T-S state feedback with integral term."""

    name: str = "case1"
    K1: list[list[float]] = field(default_factory=lambda: [list(row) for row in PAPER_K1])
    K2: list[float] = field(default_factory=lambda: list(PAPER_K2))
    premise: str = "v_C"  # i_L | v_C | y
    premise_lo: float = -30.0
    premise_hi: float = 30.0


@dataclass
class Case2Cfg(CaseCfg):
    """Eq. (39): adaptive single neuron; our gradient law for a, b, phi (see controllers/case2.py)."""

    name: str = "case2"
    eta: float = 1.0
    P2: float = 1200.0
    a0: float = 1.0
    b0: float = 1.0
    phi0: float = 0.0


@dataclass
class PICfg(CaseCfg):
    """The practitioner's discrete PI on the latest measured error, with conditional integration."""

    name: str = "pi"
    Kp: float = 0.03  # scripts/tune_pi.py: grid search on the simulated plant
    Ki: float = 100.0


@dataclass
class OracleCfg(CaseCfg):
    """The exact quasi-static inverse of the known plant as pure feed-forward (a reference line)."""

    name: str = "oracle"


@dataclass
class Case3Cfg(CaseCfg):
    """The paper's two-stage adaptive predictive controller (`narmax_ctrl.online.Case3Settings`)."""

    name: str = "case3"
    adapt_model: bool = Case3Settings.adapt_model
    adapt_controller: bool = Case3Settings.adapt_controller
    alpha_P: float = Case3Settings.alpha_P  # safety factors of the learning-rate bounds (14), (23), (24)
    alpha_C: float = Case3Settings.alpha_C
    alpha_X: float = Case3Settings.alpha_X
    eta_bar_P: float = Case3Settings.eta_bar_P
    eta_bar_C: float = Case3Settings.eta_bar_C
    eta_bar_X: float = Case3Settings.eta_bar_X
    eps: float = Case3Settings.eps
    predictive: str = Case3Settings.predictive  # p: u_X = K1 e (the paper's C_X) | pi: Kp_X e + Ki_X sum(e) Ts
    K1: float = Case3Settings.K1
    Kp_X: float = Case3Settings.Kp_X
    Ki_X: float = Case3Settings.Ki_X
    #: the paper's switch s from two model predictions; false: u_X applied every step
    switch_s: bool = Case3Settings.switch_s
    controller_error: str = Case3Settings.controller_error  # plant | model
    ctrl_hist: str = Case3Settings.ctrl_hist  # applied | u_F
    plant_jacobian: str = Case3Settings.plant_jacobian  # backprop | difference
    theorem4: bool = Case3Settings.theorem4
    model_switch: bool = Case3Settings.model_switch
    switch_k: float = Case3Settings.switch_k
    switch_back_steps: int = Case3Settings.switch_back_steps
    b0_guard: bool = Case3Settings.b0_guard
    b0_band: list[float] = field(default_factory=lambda: list(Case3Settings.b0_band))
    #: robust online learning (docs/interpretation.md, "Robust online learning")
    adapt: bool = Case3Settings.adapt  # false: no online update at all (Theorems 2, 3, 4)
    teach: str = Case3Settings.teach  # integral | u_X: Theorem 4's teaching signal
    leak: float = Case3Settings.leak  # sigma-modification toward the offline weights, per period
    trust_radius: float = Case3Settings.trust_radius  # |W_C - W_C0| <= trust_radius |W_C0| (0: off)
    learn_band: float = Case3Settings.learn_band  # learning pauses while |e| > learn_band * offline one-step RMSE
    dead_zone: float = Case3Settings.dead_zone  # soft dead zone in units of the noise estimate (0: off)
    noise_tau: int = Case3Settings.noise_tau


# -- logging and the run ---------------------------------------------------------------
@dataclass
class LogCfg:
    tensorboard: bool = True
    tb_every: int = 100  # reporting samples between TensorBoard points
    figures: bool = True
    progress: bool = True  # progress bar (only shown on a terminal)


# -- offline stage ------------------------------------------------------------------------------
@dataclass
class ExcitationCfg:
    """Identification input (Step 1); see `narmax_ctrl.excitation`."""

    kind: str = "blocks"  # blocks | aprbs | white | multisine | chirp
    n_samples: int = 20_000
    #: level bounds; null: the steady inputs the scenario's reference needs, widened by `margin`
    lo: float | None = None
    hi: float | None = None
    margin: float = 0.12
    # blocks: alternating slow (low-passed) and fast APRBS
    block_s: float = 0.1
    fast_hold_min: int = 1
    fast_hold_max: int = 10
    fast_amp: float | None = 0.1
    slow_hold_min_s: float = 0.01
    slow_hold_max_s: float = 0.04
    lp_tau_s: float = 2e-3
    # aprbs
    hold_min: int = 1
    hold_max: int = 50
    # multisine / chirp
    f_min: float = 1.0
    f_max: float = 1000.0
    n_freqs: int = 30


@dataclass
class DataCfg:
    split: list[float] = field(default_factory=lambda: [0.6, 0.2, 0.2])  # train / validation / test, in time order
    batch_size: int = 256
    #: condition (27): the data's y range must reach the reference's extremes within this fraction of its span
    y_tol_frac: float = 0.05
    #: the needed steady inputs may lie this far outside the data's u range
    u_tol: float = 0.0


@dataclass
class PSOCfg:
    variant: str = "paper"  # paper (w = 1, c1 = c2 = 1, one random number per particle) | constriction
    v_max: float | None = 0.5  # velocity clamp per coordinate
    inertia: float | None = None  # null: the variant's value
    c1: float | None = None
    c2: float | None = None
    per_dimension: bool | None = None


@dataclass
class RLOCfg:
    particles: int = 20
    iterations: int = 10
    epochs: int = 2  # BP epochs per particle and iteration
    lr: float = 1e-2
    rho: float = 0.5
    mode: str = "baldwinian"  # baldwinian | lamarckian | multistart
    #: local convergence of the winner: L-BFGS iterations (lbfgs) or epochs (adam)
    final_epochs: int = 500
    final_optimizer: str = "lbfgs"  # lbfgs | adam
    final_lr_ratio: float = 0.01  # adam: learning rate decays to lr * this
    pso: PSOCfg = field(default_factory=PSOCfg)


@dataclass
class ModelCfg:
    """`NarxPlant`, eq. (28)."""

    u_lags: list[int] = field(default_factory=lambda: [0, 1, 3])
    y_lags: list[int] = field(default_factory=lambda: [1, 2])
    hidden: int = 8
    activation: str = "tanh"
    S_u: float = 1.0
    S_y: float = 1.0 / 24.0
    #: RLO fitness: Xi_2 from the free-run (30) error on validation (true) or one-step (28) (false)
    val_free_run: bool = True
    rlo: RLOCfg = field(default_factory=RLOCfg)


@dataclass
class ControllerCfg:
    """`FuzzyController`, eqs. (6a), (7), (8), trained as an inverse of the plant."""

    p: int = 2
    q: int = 3
    n: int = 3
    M: int = 5
    width_floor: float = 0.05
    training: str = "specialized"  # specialized (through the frozen model) | direct (the paper's pairs, eq. (29))
    rlo: RLOCfg = field(default_factory=RLOCfg)


@dataclass
class TrainOfflineConfig:
    plant: PlantCfg = MISSING
    scenario: ScenarioCfg = MISSING
    excitation: ExcitationCfg = field(default_factory=ExcitationCfg)
    data: DataCfg = field(default_factory=DataCfg)
    model: ModelCfg = field(default_factory=ModelCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    seed: int = 0
    #: trained checkpoints are kept under <cache_dir>/<hash of everything above>/
    cache_dir: str = "outputs/cache"
    progress: bool = True


@dataclass
class OnlineCfg:
    #: python: the NumPy/numba step; c: the exported C step, compiled with the system compiler (Case 3 only)
    backend: str = "python"
    c_dtype: str = "double"  # double | float (for backend=c)


@dataclass
class ExportCfg:
    dtype: str = "double"  # double | float
    #: where the C files go; null: the run folder
    out_dir: str | None = None


@dataclass
class RunOnlineConfig:
    plant: PlantCfg = MISSING
    scenario: ScenarioCfg = MISSING
    case: CaseCfg = MISSING
    #: the offline stage Case 3 starts from (found in the cache by its hash, or trained first)
    excitation: ExcitationCfg = field(default_factory=ExcitationCfg)
    data: DataCfg = field(default_factory=DataCfg)
    model: ModelCfg = field(default_factory=ModelCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    cache_dir: str = "outputs/cache"
    #: Case 3: take the offline checkpoints from this folder (a train-offline run or a cache entry) instead
    #: of the cache; they must match the offline configuration
    offline_dir: str | None = None
    online: OnlineCfg = field(default_factory=OnlineCfg)
    #: simulated time [s]; null: the scenario's (1 s for the buck converter's scenarios)
    duration: float | None = None
    #: grid of every metric and saved trajectory [s]; null: the scenario's (1e-4 s for the buck converter)
    report_dt: float | None = None
    seed: int = 0
    #: |y| beyond this counts as divergence [V]
    y_bound: float = 500.0
    #: metrics skip the first reference period; None: the reference's own period (0 if aperiodic)
    settle_s: float | None = None
    log: LogCfg = field(default_factory=LogCfg)


@dataclass
class TsAnalysisConfig(TrainOfflineConfig):
    """`ts-analysis`: the plant model identified at every `Ts` of a log grid (Remark 1, Fig. 1)."""

    ts_grid: list[float] = field(default_factory=lambda: [2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3])
    excitation_s: float = 2.0  # the same excitation duration at every Ts [s]
    ubsp_factor: float = 2.0  # UBSP: the largest Ts with sum|e_mod| within this factor of the corner's


@dataclass
class ExportConfig(RunOnlineConfig):
    """`export-c`: the Case 3 controller of a run-online configuration, as a C library."""

    export: ExportCfg = field(default_factory=ExportCfg)


# -- validation ----------------------------------------------------------------------------
# Values that belong to one component (plant parameters, controller gains,
# reference shape) are checked by that component's constructor; the builders
# in `experiment.py` prefix its message with the config group. Here: the
# run-level values, and that every number is finite.


def _check_finite(node: Any, prefix: str) -> None:
    """Every float in the tree is finite."""
    for f in fields(node):
        value, key = getattr(node, f.name), f"{prefix}{f.name}"
        if is_dataclass(value):
            _check_finite(value, key + ".")
        elif isinstance(value, float):
            _require(math.isfinite(value), key, "a finite number", value)
        elif isinstance(value, list):
            flat = [v for row in value for v in (row if isinstance(row, list) else [row])]
            _require(all(math.isfinite(v) for v in flat if isinstance(v, float)), key, "finite numbers", value)


def resolve(cfg: RunOnlineConfig) -> RunOnlineConfig:
    """Fill the run-level values left to the scenario (`duration`, `report_dt`)."""
    import dataclasses

    return dataclasses.replace(
        cfg,
        duration=cfg.duration if cfg.duration is not None else cfg.scenario.duration,
        report_dt=cfg.report_dt if cfg.report_dt is not None else cfg.scenario.report_dt,
    )


#: seeds are handed to NumPy, torch and numba, which take unsigned 32-bit values
MAX_SEED = 2**32 - 1


def _validate_offline_inputs(cfg: RunOnlineConfig | TrainOfflineConfig) -> None:
    """The data and lag settings both commands share (the offline stage is trained by either)."""
    d, n = cfg.data, cfg.excitation.n_samples
    _require(d.batch_size >= 1, "data.batch_size", ">= 1", d.batch_size)
    _require(d.y_tol_frac >= 0, "data.y_tol_frac", ">= 0", d.y_tol_frac)
    _require(d.u_tol >= 0, "data.u_tol", ">= 0", d.u_tol)
    _require(len(d.split) == 3 and all(f > 0 for f in d.split) and abs(sum(d.split) - 1) < 1e-9, "data.split",
             "three positive fractions (train, validation, test) that sum to 1", d.split)  # fmt: skip
    _require(n >= 100, "excitation.n_samples", ">= 100", n)
    part = int(n * min(d.split))
    lags = {"model.u_lags": max(cfg.model.u_lags, default=0), "model.y_lags": max(cfg.model.y_lags, default=0),
            "controller.p": cfg.controller.p, "controller.q": cfg.controller.q}  # fmt: skip
    key, longest = max(lags.items(), key=lambda kv: kv[1])
    _require(longest < part // 2, key, f"a lag below half the smallest data part ({part} samples of "
             f"excitation.n_samples = {n} x data.split)", longest)  # fmt: skip


def validate(cfg: RunOnlineConfig | TrainOfflineConfig) -> None:
    """Raise `ConfigError` on the first out-of-range value."""
    _check_finite(cfg, "")
    _require(isinstance(cfg.seed, int) and 0 <= cfg.seed <= MAX_SEED, "seed", f"an integer in [0, {MAX_SEED}]",
             cfg.seed)  # fmt: skip
    _require(cfg.plant.Ts > 0, "plant.Ts", "> 0", cfg.plant.Ts)
    for key in ("load_step", "vin_step"):
        step = getattr(cfg.scenario, key)
        _require(step is None or (len(step) == 2 and step[0] >= 0 and step[1] > 0), f"scenario.{key}",
                 "[time >= 0, value > 0] or null", step)  # fmt: skip
    _validate_offline_inputs(cfg)
    _require(
        cfg.scenario.u_min < cfg.scenario.u_max,
        "scenario.u_min",
        f"< scenario.u_max = {cfg.scenario.u_max}",
        cfg.scenario.u_min,
    )
    if isinstance(cfg, RunOnlineConfig):
        _require(cfg.case.Ts is None or cfg.case.Ts > 0, "case.Ts", "> 0 (or null for plant.Ts)", cfg.case.Ts)
        cfg = resolve(cfg)
        _require(cfg.duration > 0, "duration", "> 0", cfg.duration)
        _require(cfg.report_dt > 0, "report_dt", "> 0", cfg.report_dt)
        _require(cfg.y_bound > 0, "y_bound", "> 0", cfg.y_bound)
        _require(cfg.settle_s is None or cfg.settle_s >= 0, "settle_s", ">= 0 (or null)", cfg.settle_s)
        _require(cfg.log.tb_every >= 1, "log.tb_every", ">= 1", cfg.log.tb_every)


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (the YAML files extend them)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="base_run_online", node=RunOnlineConfig)
    cs.store(name="base_train_offline", node=TrainOfflineConfig)
    cs.store(name="base_export_c", node=ExportConfig)
    cs.store(name="base_ts_analysis", node=TsAnalysisConfig)
    cs.store(group="plant", name="base_buck", node=BuckCfg)
    cs.store(group="plant", name="base_tank", node=TankCfg)
    cs.store(group="scenario", name="base_scenario", node=ScenarioCfg)
    cs.store(group="case", name="base_case1", node=Case1Cfg)
    cs.store(group="case", name="base_case2", node=Case2Cfg)
    cs.store(group="case", name="base_pi", node=PICfg)
    cs.store(group="case", name="base_oracle", node=OracleCfg)
    cs.store(group="case", name="base_case3", node=Case3Cfg)
