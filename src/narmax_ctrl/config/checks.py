"""The range checks of a composed configuration, command by command (`validate`), and the keys a command so
configured will not read (`unused_keys`).

Library code receives the dataclass instances (`OmegaConf.to_object`), never an OmegaConf node; `validate`
rejects an out-of-range value with one line that names the key. Each key has one validator (`rules.owns`):
the plant's period and the scenario in `scenario_checks`, the case in `case_checks`, the `offline:` node in
`offline_checks`, the run's own keys here. Values that belong to one component (plant parameters, controller
gains, reference shape) are checked by that component's constructor; the builders in `build.py` prefix its
message with the config group.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

from .. import arguments as arg
from ..arguments import MAX_SEED  # noqa: F401  (config.MAX_SEED)
from .case_checks import check_case3, check_case_period
from .nodes import controller_period, normalize, resolve
from .offline_checks import check_offline, check_record_file, offline_unused
from .overrides import given_unused
from .rules import ConfigError, check_finite, check_lists, owns, refuse, require, shared, under
from .scenario_checks import check_plant, check_scenario, reference_unused
from .schema import (
    ONLINE_BACKENDS,
    Case3Cfg,
    DataCfg,
    ExportCfg,
    ExportConfig,
    OnlineCfg,
    RunOnlineConfig,
    TrainOfflineConfig,
    TsAnalysisConfig,
    ValidateModelConfig,
)

#: the values of `export.dtype` and `online.c_dtype`
C_DTYPES = ("double", "float")


@owns("offline_dir")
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


@owns("seed")
def _check_seed(seed: Any) -> None:
    shared(arg.seed, seed, "seed")


@owns("duration", "report_dt", "y_bound", "settle_s", "log.tb_every")
def _check_loop(cfg: RunOnlineConfig) -> None:
    """The closed loop's length, grid, divergence bound, metrics window and TensorBoard spacing (`cfg` resolved)."""
    for key in ("duration", "report_dt", "y_bound"):
        shared(arg.positive, getattr(cfg, key), key)
    if cfg.settle_s is not None:
        shared(arg.nonnegative, cfg.settle_s, "settle_s")
    require(cfg.settle_s is None or cfg.settle_s < cfg.duration, "settle_s",
            f"< duration = {cfg.duration:g} s (the metrics are taken after settle_s)", cfg.settle_s)  # fmt: skip
    require(cfg.log.tb_every >= 1, "log.tb_every", ">= 1", cfg.log.tb_every)


@owns("online")
def _check_online(online: OnlineCfg, case3: bool) -> None:
    """The step the loop runs (`case3`: the case is Case 3, the only one with a C step)."""
    require(online.backend in ONLINE_BACKENDS, "online.backend", "'auto', 'python' or 'c'", online.backend)
    require(online.c_dtype in C_DTYPES, "online.c_dtype", "'double' or 'float'", online.c_dtype)
    if online.backend == "c" and not case3:
        raise ConfigError("online.backend=c exports Case 3 only (case=case3)")


@owns("export")
def _check_export(export: ExportCfg) -> None:
    require(export.dtype in C_DTYPES, "export.dtype", "'double' or 'float'", export.dtype)
    require(export.out_dir is None or bool(export.out_dir.strip()), "export.out_dir",
            "a folder, or null for the run folder", export.out_dir)  # fmt: skip


@owns("data.path")
def _check_record_given(data: DataCfg) -> None:
    """validate-model's record (relative to the `offline:` node)."""
    if not data.path:
        refuse("data.path", " must name the record file to validate on (CSV or NPZ)")


@owns("max_lag")
def _check_validate_model(cfg: ValidateModelConfig) -> None:
    """`validate-model`'s configuration: the record file's settings, the model's folder, the lags."""
    with under("offline"):
        check_record_file(cfg.offline.data)
    offline_folder(cfg.offline_dir)
    with under("offline"):
        _check_record_given(cfg.offline.data)
    require(cfg.max_lag >= 1, "max_lag", ">= 1", cfg.max_lag)


def _uses(key: str, unused: dict[str, str]) -> bool:
    """The command reads `key`: neither it nor a section above it is unused."""
    return not given_unused([key], unused)


def validate(cfg: RunOnlineConfig | TrainOfflineConfig | ValidateModelConfig) -> None:
    """Raise `ConfigError` on the first out-of-range value."""
    if isinstance(cfg, ValidateModelConfig):
        check_finite(cfg)
        _check_validate_model(cfg)
        return
    cfg = normalize(cfg)
    check_lists(cfg)
    check_finite(cfg)
    _check_seed(cfg.seed)
    check_plant(cfg.plant)
    check_scenario(cfg.scenario)
    if is_dataclass(cfg.case):
        check_case_period(cfg.case)
    unused = unused_keys(cfg)
    with under("offline"):
        period = None if isinstance(cfg, TsAnalysisConfig) else controller_period(cfg)  # ts_grid: one per period
        check_offline(cfg.offline, period, _uses("offline.cache_dir", unused))
    if not isinstance(cfg, RunOnlineConfig):
        return
    run = resolve(cfg)
    _check_loop(run)
    if isinstance(cfg.case, Case3Cfg):
        if cfg.offline_dir is not None:
            offline_folder(cfg.offline_dir, "plant_model.pt and controller.pt")
        check_case3(cfg.case, controller_period(cfg), None if isinstance(cfg, ExportConfig) else run.duration)
    if isinstance(cfg, ExportConfig):
        _check_export(cfg.export)
    _check_online(cfg.online, isinstance(cfg.case, Case3Cfg))


# -- keys a command does not read ----------------------------------------------------------------------------
def unused_keys(cfg: Any) -> dict[str, str]:
    """The keys (or groups) of a composed configuration the command will not read, each with why.

    A key given on the command line that falls under one of them is warned about, not refused: a sweep
    may vary a key that only some of its jobs read. The offline cache's key leaves them out too
    (`offline.cache.stage_inputs`): a key listed here must be one the command does not read."""
    if isinstance(cfg, ValidateModelConfig):
        why = "validate-model reads the record and the model of offline_dir; the offline stage does not run"
        out = dict.fromkeys((f"offline.{f.name}" for f in fields(cfg.offline) if f.name != "data"), why)
        out |= {f"offline.data.{k}": why for k in ("split", "batch_size", "y_tol_frac", "u_tol")}
        return out | {"offline.data.despike": "validate-model judges the model against the record as measured"}
    cfg = normalize(cfg)
    out = reference_unused(cfg.scenario.reference)
    if isinstance(cfg, TsAnalysisConfig):
        why = "ts-analysis identifies the plant model only, at every period of ts_grid"
        out |= {"offline.controller": why, "offline.cache_dir": why, "plant.Ts": "ts_grid sets the period",
                "offline.excitation.n_samples": "excitation_s sets the record length at every period"}  # fmt: skip
        return _offline(cfg, trains_controller=False) | out
    if isinstance(cfg, TrainOfflineConfig):
        if is_dataclass(cfg.case):
            why = "train-offline reads only case.Ts of a case (the period the stage is identified at)"
            out |= {f"case.{f.name}": why for f in fields(cfg.case) if f.name != "Ts"}
        if cfg.offline.data.path:
            out["offline.cache_dir"] = ("a model identified from a record is not cached (the file's content is not "
                                        "hashed)")  # fmt: skip
        return _offline(cfg, trains_controller=True) | out
    if not isinstance(cfg.case, Case3Cfg):
        why = f"case={cfg.case.name} has no offline stage (case3 has)"
        out |= dict.fromkeys(("offline", "offline_dir"), why)
    else:
        out |= _offline(cfg, trains_controller=True)
    if cfg.online.backend == "python":
        out["online.c_dtype"] = "online.backend=python"
    elif cfg.online.backend == "auto" and not isinstance(cfg.case, Case3Cfg):
        out["online.c_dtype"] = f"online.backend=auto runs the Python step for case={cfg.case.name}"
    if isinstance(cfg, ExportConfig):
        why = "export-c writes the controller; it runs no loop"
        out |= dict.fromkeys(("online", "duration", "report_dt", "y_bound", "settle_s", "log"), why)
    return out


def _offline(cfg: TrainOfflineConfig | RunOnlineConfig, trains_controller: bool) -> dict[str, str]:
    """The `offline:` node's unused keys, named in full."""
    return {f"offline.{k}": why for k, why in offline_unused(cfg.offline, trains_controller).items()}
