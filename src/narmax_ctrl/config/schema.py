"""Typed configuration schemas (Hydra structured configs).

The YAML files under `configs/` fill these dataclasses; a mistyped key or a wrong type is rejected
by Hydra while composing. Defaults are taken from the classes they configure (`Case3Settings`,
`RLOSettings`, the constructors' defaults, `BuckParams`), so each is stated once. A component's
`_target_` names its class (`narmax_ctrl.build` constructs it); a user's plug-in is a plain mapping
with `_target_`, typed by `nodes.normalize` into a `Plugin*Cfg`. The `offline:` node every command that
trains or loads the offline stage holds is in `offline_schema` (re-exported here).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any

from omegaconf import MISSING

from ..controllers import DiscretePI, SingleNeuron, TSFuzzyIntegral
from ..controllers.case1 import PAPER_K1, PAPER_K2
from ..online.settings import Case3Settings
from ..plants import BuckConverter, HeatedTank
from ..plants.buck import BuckParams
from .offline_schema import (  # noqa: F401  (re-exported: the configuration's classes in one namespace)
    ColumnsCfg,
    ControllerCfg,
    DataCfg,
    EchoEstimateCfg,
    ExcitationCfg,
    ModelCfg,
    OfflineCfg,
    PolyCfg,
    PSOCfg,
    RLOCfg,
    StabilityCfg,
    StageCfg,
)


def _default(cls: type, name: str) -> Any:
    """The default of a constructor argument: the schema states no default of its own."""
    return inspect.signature(cls).parameters[name].default


# -- plant --------------------------------------------------------------------------
#: keys of a component's configuration that are not arguments of its constructor
RESERVED = ("_target_", "name", "Ts", "kwargs")


@dataclass
class PlantCfg:
    name: str = MISSING
    #: sampling period every case uses unless `case.Ts` overrides it [s]
    Ts: float = 1e-4
    #: the class (import path); the other keys, but `name` and `Ts`, are its constructor's keyword arguments
    _target_: str = MISSING


@dataclass
class PluginPlantCfg(PlantCfg):
    """A user's plant: `_target_` and its constructor's keyword arguments, from the user's YAML file."""

    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class BuckCfg(PlantCfg):
    """`narmax_ctrl.plants.BuckConverter`; circuit values from Section 2 of the paper."""

    name: str = "buck"
    _target_: str = "narmax_ctrl.plants.BuckConverter"
    integrator: str = _default(BuckConverter, "integrator")  # zoh | solve_ivp
    uncertainty: bool = _default(BuckConverter, "uncertainty")  # Delta(t) on the load
    delay: bool = _default(BuckConverter, "delay")  # the zeta v_o(t - tau) term
    noise_std: float = _default(BuckConverter, "noise_std")  # measurement noise on v_o [V]
    x0: list[float] = field(default_factory=lambda: list(_default(BuckConverter, "x0")))
    #: spacing of the plant's internal output history (accuracy of the delayed term)
    history_dt: float = _default(BuckConverter, "history_dt")
    delay_rtol: float = _default(BuckConverter, "delay_rtol")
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
    _target_: str = "narmax_ctrl.plants.HeatedTank"
    Ts: float = _default(HeatedTank, "Ts")
    tau: float = _default(HeatedTank, "tau")  # thermal time constant [s]
    K: float = _default(HeatedTank, "K")  # temperature rise at full power [K]
    T_a: float = _default(HeatedTank, "T_a")  # ambient [degC]
    c: float = _default(HeatedTank, "c")  # heater nonlinearity
    delay: float = _default(HeatedTank, "delay")  # transport delay [s] (below Ts: u_k must reach y_k)
    history_dt: float = _default(HeatedTank, "history_dt")
    noise_std: float = _default(HeatedTank, "noise_std")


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
    file: str | None = None  # CSV with exactly two columns t, r (a header line allowed; more columns are refused)


@dataclass
class PluginReferenceCfg:
    """A user's reference: `_target_` (a `narmax_ctrl.signals.Reference`) and its keyword arguments."""

    _target_: str
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class ScenarioCfg:
    name: str = "paper"
    u_min: float = -1.0
    u_max: float = 1.0
    #: a `ReferenceCfg` (the shipped scenarios pull its schema in) or a user's `_target_` with arguments
    reference: Any = None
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
class PluginCaseCfg(CaseCfg):
    """A user's controller (a `narmax_ctrl.controllers.Controller`): `_target_` and its keyword arguments."""

    _target_: str = MISSING
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class Case1Cfg(CaseCfg):
    """Eq. (38): two-rule T-S state feedback with integral term (`TSFuzzyIntegral`)."""

    name: str = "case1"
    _target_: str = "narmax_ctrl.controllers.TSFuzzyIntegral"
    K1: list[list[float]] = field(default_factory=lambda: [list(row) for row in PAPER_K1])
    K2: list[float] = field(default_factory=lambda: list(PAPER_K2))
    premise: str = _default(TSFuzzyIntegral, "premise")  # i_L | v_C | y
    premise_lo: float = _default(TSFuzzyIntegral, "premise_lo")
    premise_hi: float = _default(TSFuzzyIntegral, "premise_hi")


@dataclass
class Case2Cfg(CaseCfg):
    """Eq. (39): adaptive single neuron; our gradient law for a, b, phi (`SingleNeuron`)."""

    name: str = "case2"
    _target_: str = "narmax_ctrl.controllers.SingleNeuron"
    eta: float = _default(SingleNeuron, "eta")
    P2: float = _default(SingleNeuron, "P2")
    a0: float = _default(SingleNeuron, "a0")
    b0: float = _default(SingleNeuron, "b0")
    phi0: float = _default(SingleNeuron, "phi0")


@dataclass
class PICfg(CaseCfg):
    """The practitioner's discrete PI on the latest measured error, with conditional integration (`DiscretePI`)."""

    name: str = "pi"
    _target_: str = "narmax_ctrl.controllers.DiscretePI"
    Kp: float = _default(DiscretePI, "Kp")  # scripts/tune_pi.py: grid search on the simulated plant
    Ki: float = _default(DiscretePI, "Ki")


@dataclass
class OracleCfg(CaseCfg):
    """The exact quasi-static inverse of the known plant as pure feed-forward (a reference line)."""

    name: str = "oracle"
    _target_: str = "narmax_ctrl.controllers.QuasiStaticInverse"


def _schema_fields(settings: type) -> list[tuple[str, type, Any]]:
    """The fields of a settings dataclass as schema fields (tuples become lists): one source for the defaults."""
    out = []
    for f in fields(settings):
        if f.default is None:  # `float | None`: null picks the settings' own rule
            out.append((f.name, float | None, field(default=None)))
        elif isinstance(f.default, tuple):
            out.append((f.name, list[type(f.default[0])], field(default_factory=lambda d=f.default: list(d))))
        else:
            out.append((f.name, type(f.default), field(default=f.default)))
    return out


#: The paper's two-stage adaptive predictive controller: every field of `narmax_ctrl.online.Case3Settings`
#: (its defaults and comments are the documentation), with the case's `name` and `Ts`.
Case3Cfg = make_dataclass(
    "Case3Cfg", [("name", str, field(default="case3")), *_schema_fields(Case3Settings)], bases=(CaseCfg,)
)
Case3Cfg.__module__ = __name__


# -- logging and the run ---------------------------------------------------------------
@dataclass
class ProgressCfg:
    progress: bool = True  # progress bars (only shown on a terminal)


@dataclass
class LogCfg(ProgressCfg):
    tensorboard: bool = True
    tb_every: int = 100  # reporting samples between TensorBoard points
    figures: bool = True


@dataclass
class TrainOfflineConfig:
    plant: Any = MISSING  # a PlantCfg (the shipped plants' schemas) or a user's plug-in
    scenario: ScenarioCfg = MISSING
    #: the case a run of the same preset controls with (`case=...`, `experiment=paper`): the stage reads only its
    #: `Ts`, the period it is identified at, as run-online's stage does (`checks.controller_period`); null: plant.Ts
    case: Any = None
    #: the run's seed; the offline stage's too (run-online seed=3 starts from the stage train-offline seed=3 trains)
    seed: int = 0
    offline: OfflineCfg = field(default_factory=OfflineCfg)
    log: ProgressCfg = field(default_factory=ProgressCfg)


#: the values of `online.backend`
ONLINE_BACKENDS = ("auto", "python", "c")


@dataclass
class OnlineCfg:
    #: auto: Case 3 runs the exported C step where a C compiler is on PATH (compiled once into <cache_dir>/c/,
    #: or for a run from offline_dir into a temporary folder; the same numbers as the Python step to 1e-9), the
    #: Python step otherwise and for the other cases; python: the NumPy/numba step (the reference); c: the
    #: exported C step, refused without a compiler (Case 3 only). metrics.json's `backend` says which one ran
    backend: str = "auto"
    c_dtype: str = "double"  # double | float (for the C step)


@dataclass
class ExportCfg:
    dtype: str = "double"  # double | float
    #: where the C files go; null: the run folder
    out_dir: str | None = None
    #: export a controller that failed the offline structure check (S < 1, b0 du/dy in [0.5, 2]) all the same
    allow_unaccepted: bool = False


@dataclass
class RunOnlineConfig:
    plant: Any = MISSING  # a PlantCfg (the shipped plants' schemas) or a user's plug-in
    scenario: ScenarioCfg = MISSING
    case: Any = MISSING  # a CaseCfg (the shipped cases' schemas) or a user's plug-in
    seed: int = 0  # the plant's noise and, for Case 3, the offline stage's (see TrainOfflineConfig.seed)
    #: the offline stage Case 3 starts from (found in the cache by its hash, or trained first)
    offline: OfflineCfg = field(default_factory=OfflineCfg)
    #: Case 3: take the offline checkpoints from this folder (a train-offline run or a cache entry) instead
    #: of the cache; they must match the offline configuration
    offline_dir: str | None = None
    online: OnlineCfg = field(default_factory=OnlineCfg)
    #: simulated time [s]; null: the scenario's (1 s for the buck converter's scenarios)
    duration: float | None = None
    #: grid of every metric and saved trajectory [s]; null: the scenario's (1e-4 s for the buck converter)
    report_dt: float | None = None
    #: |y| beyond this counts as divergence [V]
    y_bound: float = 500.0
    #: metrics skip the first settle_s seconds (below duration); None: the reference's own period (0 if aperiodic)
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


@dataclass
class ValidateModelConfig:
    """`validate-model`: an identified plant model (a train-offline folder) against a measured record, read as
    train-offline reads one (`offline.data`: the same keys, and the same presets, `experiment=buck_measured`)."""

    offline_dir: str = MISSING
    offline: OfflineCfg = field(default_factory=OfflineCfg)
    max_lag: int = 20  # lags of the correlation tests
    #: the free run has diverged where it leaves the identification record's output mean +/- this multiple of
    #: its range (the record's own, for a checkpoint that does not record it): `free_run_diverged_at`
    divergence_bound: float = StabilityCfg.bound
