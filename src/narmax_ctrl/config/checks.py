"""Range checks of a composed configuration, and the plug-in nodes typed.

Library code receives the dataclass instances (`OmegaConf.to_object`), never an OmegaConf node;
`validate` rejects an out-of-range value with one line that names the key.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

from hydra.errors import OverrideParseException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .. import arguments as arg
from ..arguments import MAX_SEED, MAX_THREADS  # noqa: F401  (MAX_SEED: config.MAX_SEED)
from ..artifacts import check_creatable
from ..excitation import KINDS as EXCITATION_KINDS
from ..online.settings import Case3Settings
from .schema import (
    ONLINE_BACKENDS,
    Case3Cfg,
    DataCfg,
    ExcitationCfg,
    ExportConfig,
    PluginCaseCfg,
    PluginPlantCfg,
    PluginReferenceCfg,
    PolyCfg,
    ReferenceCfg,
    RunOnlineConfig,
    TrainOfflineConfig,
    TsAnalysisConfig,
    ValidateModelConfig,
)


class ConfigError(ValueError):
    """A configuration value is out of its allowed range."""


def composition_message(exc: BaseException) -> str:
    """A Hydra or OmegaConf composition error as one line: the key, what is wrong, what is available."""
    lines = [ln for ln in str(exc).splitlines() if ln.strip() and not ln.startswith("See https")]
    if isinstance(exc, OverrideParseException) and lines and not lines[0].startswith("Error parsing override"):
        reason = lines[0]  # the grammar's own words, which name no override
        if reason.startswith("LexerNoViableAltException") and len(lines) > 1 and "^" in lines[1]:
            at = lines[1].index("^")
            reason = f"the character {lines[0][at]!r} is not allowed unquoted" if at < len(lines[0]) else reason
        return (f"Error parsing override {exc.override!r}: {reason}; quote a value that holds spaces, brackets "
                "or non-ASCII characters: key='...'")  # fmt: skip
    src = exc if isinstance(exc, OmegaConfBaseException) else exc.__cause__
    if isinstance(src, OmegaConfBaseException) and src.full_key and src.msg:
        return f"{src.full_key}: {src.msg.splitlines()[0]}"
    options = [o for o in getattr(exc, "options", None) or [] if not o.startswith("base_")]
    parts = [ln.strip().rstrip(".") for ln in str(exc).splitlines() if ln.strip() and not ln.startswith("See https")]
    line = ": ".join(parts[: 1 if options else 2]) or type(exc).__name__
    if options:
        line += f" (available: {', '.join(options)})"
    elif line.startswith("Error parsing override"):
        line += " (write key=value)"
    return line


def in_schema(cfg: DictConfig, key: str) -> bool:
    """`key` (dotted) is a field of its section's schema in a composed configuration, or lies in a section the
    schema leaves open (a plug-in's mapping)."""
    parent, _, last = key.rpartition(".")
    node = OmegaConf.select(cfg, parent, throw_on_missing=False) if parent else cfg
    if not isinstance(node, DictConfig):
        return False
    schema = OmegaConf.get_type(node)
    return last in {f.name for f in fields(schema)} if is_dataclass(schema) else True


def _require(ok: bool, key: str, rule: str, value: Any) -> None:
    arg.require(ok, key, rule, value, ConfigError)


def _shared(check: Any, value: Any, key: str, *args: Any) -> Any:
    """The Python API's check `check` (`narmax_ctrl.arguments`) of `value` under the key `key`, its refusal a
    `ConfigError`: a configuration and a constructor share their range rules."""
    try:
        return check(value, key, *args)
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from None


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


#: the list-valued keys of fixed length: how many values, what they are (for messages), the order they must be
#: in ("increasing": strictly; None: any); a tuple default of Case 3's settings (`_case3_lists`) is one too
FIXED_LISTS: dict[str, tuple[int, str, str | None]] = {
    "plant.x0": (2, "i_L, v_C", None),
    "case.K1": (2, "a row of gains for each of the two rules", None),
    "case.K2": (2, "one integral gain per rule", None),
    "scenario.load_step": (2, "time, value", None),
    "scenario.vin_step": (2, "time, value", None),
    "data.split": (3, "train, validation, test", None),
    "model.echo_estimate.simplex": (4, "tau0, tau1 / tau0, omega, phi", None),
    "model.echo_estimate.fine_simplex": (4, "tau0, tau1 / tau0, omega, phi", None),
}
#: the list-valued keys of any length whose values must increase strictly (times)
INCREASING_LISTS = ("scenario.reference.table_t",)


def _case3_lists() -> dict[str, tuple[int, str, str | None]]:
    """Case 3's tuple-valued settings (bands: [lo, hi]) as fixed-length, increasing lists."""
    return {f"case.{f.name}": (len(f.default), "lo, hi", "increasing") for f in fields(Case3Settings)
            if isinstance(f.default, tuple)}  # fmt: skip


def _value_at(cfg: Any, key: str) -> Any:
    """The value of a dotted key, or None where a part of it is absent (a plug-in, another case)."""
    node = cfg
    for part in key.split("."):
        node = node.get(part) if isinstance(node, dict) else getattr(node, part, None)
        if node is None:
            return None
    return node


def _check_lists(cfg: Any) -> None:
    """Every list-valued key: its length (where fixed), its order (where one is required), finite numbers."""
    shapes = FIXED_LISTS | _case3_lists() | dict.fromkeys(INCREASING_LISTS, (None, "", "increasing"))
    for key, (length, names, order) in shapes.items():
        value = _value_at(cfg, key)
        if not isinstance(value, list | tuple):
            continue
        if length is not None and len(value) != length:
            raise ConfigError(f"{key} must have {length} values ({names}) (got {len(value)}: {list(value)!r})")
        flat = [v for row in value for v in (row if isinstance(row, list | tuple) else [row])]
        numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in flat)
        _require(numbers and all(math.isfinite(v) for v in flat), key, "a list of finite numbers", list(value))
        if order == "increasing" and any(b <= a for a, b in itertools.pairwise(value)):
            raise ConfigError(f"{key} must increase strictly (got {list(value)!r})")


def _plugin(group: str, node: Any, cls: type) -> Any:
    """A user's component (a plain mapping with `_target_`) as its typed plug-in configuration."""
    if not isinstance(node, dict):
        return node
    d = dict(node)
    if "_target_" not in d:
        raise ConfigError(f"{group}: a plug-in names its class with _target_: module.Class (got the keys {sorted(d)})")
    target = d.pop("_target_")
    own = {f.name for f in fields(cls)}
    common = {k: d.pop(k) for k in ("name", "Ts") if k in d and k in own}
    if "name" in own:
        common.setdefault("name", target.rsplit(".", 1)[-1])
    if cls is PluginPlantCfg:  # a case may leave its period to the plant; a plant cannot
        _require("Ts" in common, "plant.Ts", "given in a plug-in plant's YAML (its sampling period [s])", None)
    return cls(_target_=target, kwargs=d, **common)


def _reference(node: Any) -> Any:
    """A scenario's reference typed: a built-in kind (a mapping without `_target_`, as a user's scenario file
    writes it: `{kind: sine, amplitude: 2}`) as a `ReferenceCfg`, a plug-in (with `_target_`) as its own."""
    if node is None:
        return ReferenceCfg()
    if isinstance(node, ReferenceCfg | PluginReferenceCfg):
        return node
    if not isinstance(node, dict):
        raise ConfigError(f"scenario.reference must be a mapping: kind: sine | step | table | file with its keys, or "
                          f"a plug-in's _target_: module.Class with its arguments (got {node!r})")  # fmt: skip
    if "_target_" in node:
        return _plugin("scenario.reference", node, PluginReferenceCfg)
    keys = {f.name for f in fields(ReferenceCfg)}
    unknown = sorted(set(node) - keys)
    if unknown:
        raise ConfigError(f"scenario.reference.{unknown[0]}: a built-in reference has no such key (it has "
                          f"{', '.join(sorted(keys))}); a plug-in reference names its class with _target_: "
                          "module.Class")  # fmt: skip
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ReferenceCfg), node))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"scenario.reference.{composition_message(exc)}") from exc


def normalize(cfg: Any) -> Any:
    """The configuration with every plug-in node typed and the reference typed (its default where missing)."""
    changes: dict[str, Any] = {"plant": _plugin("plant", cfg.plant, PluginPlantCfg)}
    ref = _reference(cfg.scenario.reference)
    changes["scenario"] = dataclasses.replace(cfg.scenario, reference=ref)
    if hasattr(cfg, "case"):
        changes["case"] = _plugin("case", cfg.case, PluginCaseCfg)
    return dataclasses.replace(cfg, **changes)


def resolve(cfg: RunOnlineConfig) -> RunOnlineConfig:
    """The plug-ins typed (`normalize`), and the run-level values left to the scenario (`duration`, `report_dt`)."""
    cfg = normalize(cfg)
    return dataclasses.replace(
        cfg,
        duration=cfg.duration if cfg.duration is not None else cfg.scenario.duration,
        report_dt=cfg.report_dt if cfg.report_dt is not None else cfg.scenario.report_dt,
    )


#: the keys of the shipped reference each kind reads
REFERENCE_KEYS: dict[str, tuple[str, ...]] = {
    "sine": ("amplitude", "omega", "offset", "phase"),
    "step": ("step_initial", "step_final", "step_time"),
    "table": ("table_t", "table_r"),
    "file": ("file",),
}
#: the excitation keys each kind reads, besides kind, n_samples, lo, hi and margin
EXCITATION_KEYS: dict[str, tuple[str, ...]] = {
    "blocks": ("block", "fast_hold_min", "fast_hold_max", "fast_amp", "slow_hold_min", "slow_hold_max", "lp_tau",
               "block_s", "slow_hold_min_s", "slow_hold_max_s", "lp_tau_s"),
    "aprbs": ("hold_min", "hold_max"),
    "white": (),
    "multisine": ("f_min", "f_max", "n_freqs"),
    "chirp": ("f_min", "f_max"),
}  # fmt: skip

MAX_HOLD_PERIODS = 2**31 - 1  # case.jump_hold in periods: the C step counts them in a long (32 bits on a MCU)
ECHO_MODES = ("off", "plant", "estimate")  # model.echo


def validate_data(d: DataCfg) -> None:
    """The record-file settings (`data.path`, `data.Ts`, `data.min_samples`)."""
    _check_finite(d, "data.")
    _require(d.Ts is None or d.Ts > 0, "data.Ts", "> 0 (or null: from the time column)", d.Ts)
    _require(d.min_samples >= 3, "data.min_samples", ">= 3", d.min_samples)
    _require(d.despike is None or d.despike > 0, "data.despike", "> 0 (output units) or null", d.despike)


def offline_folder(value: str | None, holds: str = "plant_model.pt") -> Path:
    """`offline_dir` as a folder that exists; refused when empty (the working directory), a file or absent.

    `holds`: the checkpoints the command reads from it, for the message."""
    what = f"a train-offline run folder, the one with {holds}"
    if value is None or not value.strip():
        raise ConfigError(f"offline_dir must name {what} (empty would look in the working directory)")
    folder = Path(value).expanduser()
    try:
        folder.stat()
    except FileNotFoundError:
        raise ConfigError(f"offline_dir: no such folder {folder} (it must be {what})") from None
    except OSError as exc:  # permission denied on a folder above it: the OS's words
        raise ConfigError(f"offline_dir: {folder} cannot be read ({exc.strerror or exc})") from None
    if not folder.is_dir():
        raise ConfigError(f"offline_dir must be {what} ({folder} is a file)")
    return folder


def _validate_excitation(ex: ExcitationCfg, Ts: float | None) -> None:
    """The excitation keys its kind reads (`Ts`: the period it is sampled at; None: several, checked per period)."""
    if ex.kind not in EXCITATION_KINDS:
        allowed = ", ".join(EXCITATION_KINDS)
        raise ConfigError(f"excitation.kind: unknown excitation kind {ex.kind!r}; allowed: {allowed}")
    _require(ex.margin >= 0, "excitation.margin", ">= 0 (x input scale)", ex.margin)
    if ex.lo is not None and ex.hi is not None:
        _require(ex.lo < ex.hi, "excitation.lo", f"< excitation.hi = {ex.hi:g}", ex.lo)
    if ex.kind == "blocks":
        _require(ex.block > 0, "excitation.block", "> 0 (x time scale)", ex.block)
        _require(1 <= ex.fast_hold_min <= ex.fast_hold_max, "excitation.fast_hold_min",
                 f"in [1, excitation.fast_hold_max = {ex.fast_hold_max}] (samples)", ex.fast_hold_min)  # fmt: skip
        _require(ex.fast_amp is None or ex.fast_amp > 0, "excitation.fast_amp", "> 0 or null", ex.fast_amp)
        _require(ex.slow_hold_min > 0, "excitation.slow_hold_min", "> 0 (x time scale)", ex.slow_hold_min)
        _require(ex.slow_hold_min <= ex.slow_hold_max, "excitation.slow_hold_max",
                 f">= excitation.slow_hold_min = {ex.slow_hold_min:g}", ex.slow_hold_max)  # fmt: skip
        _require(ex.lp_tau >= 0, "excitation.lp_tau", ">= 0 (x time scale)", ex.lp_tau)
        for key in ("block_s", "slow_hold_min_s", "slow_hold_max_s"):
            _require(getattr(ex, key) is None or getattr(ex, key) > 0, f"excitation.{key}", "> 0 [s] or null",
                     getattr(ex, key))  # fmt: skip
        _require(ex.lp_tau_s is None or ex.lp_tau_s >= 0, "excitation.lp_tau_s", ">= 0 [s] or null", ex.lp_tau_s)
        lo_s, hi_s = ex.slow_hold_min_s, ex.slow_hold_max_s
        _require(lo_s is None or hi_s is None or lo_s <= hi_s, "excitation.slow_hold_max_s",
                 f">= excitation.slow_hold_min_s = {lo_s} s", hi_s)  # fmt: skip
    elif ex.kind == "aprbs":
        _require(1 <= ex.hold_min <= ex.hold_max, "excitation.hold_min",
                 f"in [1, excitation.hold_max = {ex.hold_max}] (samples)", ex.hold_min)  # fmt: skip
    elif ex.kind in ("multisine", "chirp"):
        low = ex.f_min > 0 if ex.kind == "multisine" else ex.f_min >= 0
        _require(low, "excitation.f_min", "> 0 [Hz]" if ex.kind == "multisine" else ">= 0 [Hz]", ex.f_min)
        _require(ex.f_min <= ex.f_max, "excitation.f_max", f">= excitation.f_min = {ex.f_min:g} Hz", ex.f_max)
        if Ts is not None:
            _require(ex.f_max < 0.5 / Ts, "excitation.f_max", f"below the Nyquist frequency {0.5 / Ts:g} Hz of "
                     f"the period {Ts:g} s", ex.f_max)  # fmt: skip
        if ex.kind == "multisine":  # more frequencies than a record resolves are no excitation (and no memory)
            _require(1 <= ex.n_freqs <= ex.n_samples // 2, "excitation.n_freqs",
                     f"in [1, excitation.n_samples / 2 = {ex.n_samples // 2}]", ex.n_freqs)  # fmt: skip


def _validate_reference(ref: Any) -> None:
    """The shipped reference's keys of its kind (a plug-in's are its constructor's business)."""
    if not isinstance(ref, ReferenceCfg):
        return
    kinds = tuple(REFERENCE_KEYS)
    _require(ref.kind in kinds, "scenario.reference.kind", f"one of {kinds}", ref.kind)
    if ref.kind == "sine":  # a constant is kind=step; a negative frequency is a phase shift
        _require(ref.omega > 0, "scenario.reference.omega", "> 0 [rad/s]", ref.omega)
    if ref.kind == "step":  # a step before the run starts is a constant: say so with step_time=0
        _require(ref.step_time >= 0, "scenario.reference.step_time", ">= 0 [s]", ref.step_time)
    if ref.kind == "file":
        _require(bool(ref.file and ref.file.strip()), "scenario.reference.file",
                 "a CSV file with the columns t, r (for kind=file)", ref.file)  # fmt: skip


#: `model.poly.selection` (`offline.crossval`, `offline.structure`)
POLY_SELECTIONS = ("auto", "validation", "cv")
#: the `model` keys each plant-model kind (`models.kinds`) alone reads, and why under it the others' are unused
MODEL_KIND_KEYS: dict[str, tuple[tuple[str, ...], str]] = {
    "network": (("u_lags", "y_lags", "hidden", "activation", "val_free_run", "rlo"),
                "the plant model is the network (model.kind)"),
    "polynomial": (("poly",), "the plant model is the polynomial (model.kind): its terms are searched with model.poly"),
}  # fmt: skip


def check_poly(cfg: PolyCfg) -> None:
    """`model.poly` in range (a ValueError naming the key)."""
    minima = {
        "degree": 1,
        "max_u_lag": 0,
        "max_y_lag": 1,
        "max_terms": 1,
        "els_iterations": 1,
        "noise_passes": 0,
        "output_error_evaluations": 1,
        "output_error_step": 1,
    }
    for name, lo in minima.items():
        v = getattr(cfg, name)
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
            raise ValueError(f"poly.{name} must be an integer >= {lo} (got {v!r})")
    if cfg.degree > 3:
        raise ValueError(f"poly.degree must be 1, 2 or 3 (got {cfg.degree})")
    if cfg.selection not in POLY_SELECTIONS:
        raise ValueError(f"poly.selection must be one of {POLY_SELECTIONS} (got {cfg.selection!r})")
    if not (isinstance(cfg.cv_folds, int) and not isinstance(cfg.cv_folds, bool) and cfg.cv_folds >= 2):
        raise ValueError(f"poly.cv_folds must be an integer >= 2 (got {cfg.cv_folds!r})")
    if not (isinstance(cfg.cv_repeats, int) and not isinstance(cfg.cv_repeats, bool) and cfg.cv_repeats >= 1):
        raise ValueError(f"poly.cv_repeats must be an integer >= 1 (got {cfg.cv_repeats!r})")
    if not (isinstance(cfg.cv_se, int | float) and not isinstance(cfg.cv_se, bool) and cfg.cv_se >= 0):
        raise ValueError(f"poly.cv_se must be a number >= 0 (got {cfg.cv_se!r})")
    st = cfg.stability
    if st.bound is not None and not (isinstance(st.bound, int | float) and st.bound > 0):
        raise ValueError(f"poly.stability.bound must be a number > 0 or null (got {st.bound!r})")
    counts = {"block": st.block, "levels": st.levels, "shuffles": st.shuffles, **{f"holds[{i}]": h
              for i, h in enumerate(st.holds)}}  # fmt: skip
    for name, v in counts.items():
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ValueError(f"poly.stability.{name} must be an integer >= 1 (got {v!r})")
    if not 0 <= cfg.parsimony < 1:
        raise ValueError(f"poly.parsimony must lie in [0, 1) (got {cfg.parsimony})")
    if not isinstance(cfg.output_error, bool):
        raise ValueError(f"poly.output_error must be true or false (got {cfg.output_error!r})")
    mz = cfg.max_zero
    if mz is not None and not (isinstance(mz, int | float) and not isinstance(mz, bool) and 0 < mz < math.inf):
        raise ValueError(f"poly.max_zero must be a number > 0 or null (got {mz!r})")
    lags = list(cfg.noise_lags)
    if any(not isinstance(j, int) or isinstance(j, bool) or j < 1 for j in lags) or len(set(lags)) != len(lags):
        raise ValueError(f"poly.noise_lags must be distinct integers >= 1 (got {lags})")
    ulags = list(cfg.noise_u_lags)
    if ulags and not lags:
        raise ValueError(f"poly.noise_u_lags = {ulags} needs noise terms: poly.noise_lags is empty")
    in_range = all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i <= cfg.max_u_lag for i in ulags)
    if not in_range or len(set(ulags)) != len(ulags):
        raise ValueError(f"poly.noise_u_lags must be distinct input lags in 0..poly.max_u_lag = {cfg.max_u_lag} "
                         f"(got {ulags})")  # fmt: skip


def _validate_offline_inputs(cfg: RunOnlineConfig | TrainOfflineConfig) -> None:
    """The data and lag settings both commands share (the offline stage is trained by either)."""
    d, n = cfg.data, cfg.excitation.n_samples
    validate_data(d)
    _require(d.batch_size >= 1, "data.batch_size", ">= 1", d.batch_size)
    _require(d.y_tol_frac >= 0, "data.y_tol_frac", ">= 0", d.y_tol_frac)
    _require(d.u_tol >= 0, "data.u_tol", ">= 0", d.u_tol)
    _require(len(d.split) == 3 and all(f > 0 for f in d.split) and abs(sum(d.split) - 1) < 1e-9, "data.split",
             "three positive fractions (train, validation, test) that sum to 1", d.split)  # fmt: skip
    _require(n >= 100, "excitation.n_samples", ">= 100", n)
    _require(cfg.controller.retries >= 0, "controller.retries", ">= 0", cfg.controller.retries)
    fallback = cfg.controller.fallback
    _require(fallback in ("direct", "specialized", None), "controller.fallback",
             "one of ('direct', 'specialized') or null", fallback)  # fmt: skip
    radius = cfg.controller.max_loop_radius
    _require(radius is None or (not isinstance(radius, bool) and 0 < radius < math.inf), "controller.max_loop_radius",
             "a positive number or null", radius)  # fmt: skip
    _require(cfg.model.echo in ECHO_MODES, "model.echo", f"one of {ECHO_MODES}", cfg.model.echo)
    eu, ey = cfg.model.echo_u_lags, cfg.model.echo_y_lags
    _require(len(set(eu)) == len(eu) and all(isinstance(i, int) and i >= 0 for i in eu), "model.echo_u_lags",
             "distinct integers >= 0", eu)  # fmt: skip
    _require(ey and len(set(ey)) == len(ey) and all(isinstance(j, int) and j >= 1 for j in ey), "model.echo_y_lags",
             "one or more distinct integers >= 1", ey)  # fmt: skip
    ee = cfg.model.echo_estimate
    for key in ("max_delay_fraction", "min_cycles", "max_cycles", "min_gain", "diff_step", "track_f_scale"):
        _require(getattr(ee, key) > 0, f"model.echo_estimate.{key}", "> 0", getattr(ee, key))
    counts = ("check_order", "stride", "n_refine", "polish_stride", "max_nfev", "track_window", "n_track_omega",
              "track_draws", "track_rounds")  # fmt: skip
    for key in counts:
        _require(isinstance(getattr(ee, key), int) and getattr(ee, key) >= 1, f"model.echo_estimate.{key}",
                 "an integer >= 1", getattr(ee, key))  # fmt: skip
    _require(ee.min_cycles < ee.max_cycles, "model.echo_estimate.max_cycles", "> min_cycles", ee.max_cycles)
    _require(len(ee.simplex) == 4 and len(ee.fine_simplex) == 4, "model.echo_estimate.simplex / fine_simplex",
             "four steps [tau0, tau1 / tau0, omega, phi]", [ee.simplex, ee.fine_simplex])  # fmt: skip
    _require(0 <= ee.min_zeta < 1, "model.echo_estimate.min_zeta", "in [0, 1)", ee.min_zeta)
    if "poly" in MODEL_KIND_KEYS.get(cfg.model.kind, ((), ""))[0]:
        try:
            check_poly(cfg.model.poly)
        except ValueError as exc:
            raise ConfigError(f"model.{exc}") from exc
    if d.path:  # the records' lengths are checked when they are read; no excitation
        return
    ts_grid = isinstance(cfg, TsAnalysisConfig)  # one period per grid point: the Nyquist check is per period
    _validate_excitation(cfg.excitation, None if ts_grid else offline_period(cfg))
    part = int(n * min(d.split))
    lags = {"model.u_lags": max(cfg.model.u_lags, default=0), "model.y_lags": max(cfg.model.y_lags, default=0),
            "controller.p": cfg.controller.p, "controller.q": cfg.controller.q}  # fmt: skip
    key, longest = max(lags.items(), key=lambda kv: kv[1])
    _require(longest < part // 2, key, f"a lag below half the smallest data part ({part} samples of "
             f"excitation.n_samples = {n} x data.split)", longest)  # fmt: skip


def offline_period(cfg: RunOnlineConfig | TrainOfflineConfig) -> float:
    """The period the offline stage is identified at: the controller's for a run, else the plant's."""
    case_ts = getattr(getattr(cfg, "case", None), "Ts", None)
    return case_ts if case_ts is not None else cfg.plant.Ts


def _validate_model_check(cfg: ValidateModelConfig) -> None:
    """`validate-model`'s configuration: the record file's settings, the model's folder, the lags."""
    validate_data(cfg.data)
    offline_folder(cfg.offline_dir)
    if not cfg.data.path:
        raise ConfigError("data.path must name the record file to validate on (CSV or NPZ)")
    _require(cfg.max_lag >= 1, "max_lag", ">= 1", cfg.max_lag)


def validate(cfg: RunOnlineConfig | TrainOfflineConfig | ValidateModelConfig) -> None:
    """Raise `ConfigError` on the first out-of-range value."""
    if isinstance(cfg, ValidateModelConfig):
        _validate_model_check(cfg)
        return
    cfg = normalize(cfg)
    _check_lists(cfg)
    _check_finite(cfg, "")
    _shared(arg.seed, cfg.seed, "seed")
    _shared(arg.integer, cfg.threads, "threads", 1, MAX_THREADS)  # torch threads of the offline stage
    _shared(arg.positive, cfg.plant.Ts, "plant.Ts")
    for key in ("load_step", "vin_step"):
        step = getattr(cfg.scenario, key)
        _require(step is None or (len(step) == 2 and step[0] >= 0 and step[1] > 0), f"scenario.{key}",
                 "[time >= 0, value > 0] or null", step)  # fmt: skip
    _validate_reference(cfg.scenario.reference)
    if isinstance(cfg, RunOnlineConfig):
        _require(cfg.case.Ts is None or cfg.case.Ts > 0, "case.Ts", "> 0 (or null for plant.Ts)", cfg.case.Ts)
    _validate_offline_inputs(cfg)
    _require(bool(cfg.cache_dir.strip()), "cache_dir", "a folder (empty would write into the working directory)",
             cfg.cache_dir)  # fmt: skip
    if "cache_dir" not in unused_keys(cfg):
        try:
            check_creatable(Path(cfg.cache_dir))
        except PermissionError as exc:
            raise ConfigError(f"cache_dir: {exc}") from exc
    try:
        arg.ordered(cfg.scenario.u_min, cfg.scenario.u_max, "scenario.u_min", "scenario.u_max")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if isinstance(cfg, RunOnlineConfig):
        if cfg.offline_dir is not None and isinstance(cfg.case, Case3Cfg):
            offline_folder(cfg.offline_dir, "plant_model.pt and controller.pt")
        if isinstance(cfg.case, Case3Cfg) and cfg.case.jump_hold is not None:
            Ts = cfg.case.Ts or cfg.plant.Ts
            _require(cfg.case.jump_hold / Ts <= MAX_HOLD_PERIODS, "case.jump_hold",
                     f"at most {MAX_HOLD_PERIODS:,} periods of {Ts:g} s (the C step's counter)",
                     cfg.case.jump_hold)  # fmt: skip
        if isinstance(cfg, ExportConfig):
            _require(cfg.export.out_dir is None or bool(cfg.export.out_dir.strip()), "export.out_dir",
                     "a folder, or null for the run folder", cfg.export.out_dir)  # fmt: skip
        cfg = resolve(cfg)
        for key in ("duration", "report_dt", "y_bound"):
            _shared(arg.positive, getattr(cfg, key), key)
        if cfg.settle_s is not None:
            _shared(arg.nonnegative, cfg.settle_s, "settle_s")
        if isinstance(cfg.case, Case3Cfg) and not isinstance(cfg, ExportConfig):
            _require(cfg.case.soft_start < cfg.duration, "case.soft_start",
                     f"< duration = {cfg.duration:g} s (the target would not reach a jump of the reference within "
                     "the run; 0 turns the soft start off)", cfg.case.soft_start)  # fmt: skip
        _require(cfg.settle_s is None or cfg.settle_s < cfg.duration, "settle_s",
                 f"< duration = {cfg.duration:g} s (the metrics are taken after settle_s)", cfg.settle_s)  # fmt: skip
        _require(cfg.log.tb_every >= 1, "log.tb_every", ">= 1", cfg.log.tb_every)
        _require(cfg.online.backend in ONLINE_BACKENDS, "online.backend", "'auto', 'python' or 'c'",
                 cfg.online.backend)  # fmt: skip
        _require(cfg.online.c_dtype in ("double", "float"), "online.c_dtype", "'double' or 'float'",
                 cfg.online.c_dtype)  # fmt: skip


# -- keys a command does not read ----------------------------------------------------------------------------
def _offline_unused(cfg: TrainOfflineConfig | RunOnlineConfig) -> dict[str, str]:
    """The offline settings the stage of `cfg` does not read."""
    out: dict[str, str] = {}
    if cfg.data.path:
        why = "data.path identifies the plant model from the record: no excitation, no controller"
        out |= {"excitation": why, "controller": why}
        if cfg.model.echo != "estimate":
            out["model.echo"] = ("a measured record has no plant to give the delay schedule (model.echo=estimate "
                                 "looks for it in the record)")  # fmt: skip
    else:
        why = "data.path is null: the plant is simulated"
        out |= {f"data.{k}": why for k in ("columns", "Ts", "min_samples", "despike")}
        kind = cfg.excitation.kind
        out |= {f"excitation.{k}": f"excitation.kind={kind} does not read it"
                for ks in EXCITATION_KEYS.values() for k in ks if k not in EXCITATION_KEYS.get(kind, ks)}  # fmt: skip
    if cfg.model.echo != "estimate":
        out["model.echo_estimate"] = f"model.echo={cfg.model.echo} does not look for the echo in the record"
    reads, why = MODEL_KIND_KEYS.get(cfg.model.kind, (None, ""))  # a plug-in kind's keys: its own business
    out |= {f"model.{k}": why for ks, _ in MODEL_KIND_KEYS.values() for k in ks if reads is not None and k not in reads}
    if "poly" in (reads or ()) and (cfg.data.path or isinstance(cfg, TsAnalysisConfig)):
        out["model.poly.max_zero"] = "no controller is trained on this model, so it need not be invertible"
    return out


def unused_keys(cfg: Any) -> dict[str, str]:
    """The keys (or groups) of a composed configuration the command will not read, each with why.

    A key given on the command line that falls under one of them is warned about, not refused: a sweep
    may vary a key that only some of its jobs read. The offline cache's key leaves them out too
    (`offline.cache.stage_inputs`): a key listed here must be one the command does not read."""
    cfg = normalize(cfg) if not isinstance(cfg, ValidateModelConfig) else cfg
    if isinstance(cfg, ValidateModelConfig):
        why = "validate-model reads the record, not the offline stage's data settings"
        out = {f"data.{k}": why for k in ("split", "batch_size", "y_tol_frac", "u_tol")}
        return out | {"data.despike": "validate-model judges the model against the record as measured"}
    out: dict[str, str] = {}
    ref = cfg.scenario.reference
    if isinstance(ref, ReferenceCfg):
        out |= {f"scenario.reference.{k}": f"scenario.reference.kind={ref.kind} does not read it"
                for ks in REFERENCE_KEYS.values() for k in ks if k not in REFERENCE_KEYS.get(ref.kind, ks)}  # fmt: skip
    if isinstance(cfg, TsAnalysisConfig):
        why = "ts-analysis identifies the plant model only, at every period of ts_grid"
        out |= {"controller": why, "cache_dir": why, "plant.Ts": "ts_grid sets the period",
                "excitation.n_samples": "excitation_s sets the record length at every period"}  # fmt: skip
        return _offline_unused(cfg) | out
    if isinstance(cfg, TrainOfflineConfig):
        if is_dataclass(cfg.case):
            why = "train-offline reads only case.Ts of a case (the period the stage is identified at)"
            out |= {f"case.{f.name}": why for f in fields(cfg.case) if f.name != "Ts"}
        if cfg.data.path:
            out["cache_dir"] = "a model identified from a record is not cached (the file's content is not hashed)"
        return _offline_unused(cfg) | out
    if not isinstance(cfg.case, Case3Cfg):
        why = f"case={cfg.case.name} has no offline stage (case3 has)"
        out |= dict.fromkeys(("excitation", "data", "model", "controller", "offline_dir", "cache_dir", "threads"),
                             why)  # fmt: skip
    else:
        out |= _offline_unused(cfg)
    if cfg.online.backend == "python":
        out["online.c_dtype"] = "online.backend=python"
    elif cfg.online.backend == "auto" and not isinstance(cfg.case, Case3Cfg):
        out["online.c_dtype"] = f"online.backend=auto runs the Python step for case={cfg.case.name}"
    if isinstance(cfg, ExportConfig):
        why = "export-c writes the controller; it runs no loop"
        out |= dict.fromkeys(("online", "duration", "report_dt", "y_bound", "settle_s", "log"), why)
    return out


def given_unused(overrides: list[str], unused: dict[str, str]) -> list[tuple[str, str]]:
    """The overrides (`key=value`, from the command line) that set an unused key, with why."""
    out = []
    for o in overrides:
        key = o.split("=", 1)[0].lstrip("+~")
        hit = next((p for p in unused if key == p or key.startswith(p + ".")), None)
        if hit is not None:
            out.append((key, unused[hit]))
    return out
