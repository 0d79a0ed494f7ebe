"""The offline stage of a configuration: built, trained once, and kept by the hash of what it depends on.

`train_configured(cfg, out_dir)` is `train-offline` without Hydra; `load_or_train(cfg, out_dir)` is what a
Case 3 run uses (the cached stage, trained first when absent, one process at a time).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any

from filelock import FileLock

from .. import artifacts, build, checkpoint
from ..config import (
    ConfigError,
    DataCfg,
    StageCfg,
    TrainOfflineConfig,
    controller_period,
    normalize,
    unused_keys,
    validate,
)
from ..echo import Echo
from ..models import kinds
from ..models.kinds import kind_of
from ..plants import Plant
from ..records import Record, RecordError, load_records
from ..signals import Reference
from .loop import correction_gains
from .measured import train_records
from .outputs import CONTROLLER, PLANT_MODEL, OfflineResult, Provenance, save
from .prepare import resolved
from .settings import OfflineSettings
from .stage import train

log = logging.getLogger(__name__)

#: JSON's names of the values `json.loads` returns, for messages
JSON_KINDS = {list: "array", str: "string", int: "number", float: "number", bool: "boolean", type(None): "null"}


def stage_inputs(cfg: TrainOfflineConfig) -> dict[str, Any]:
    """What the offline stage of `cfg` reads (`settings`, `objects`), by key: the plant, the scenario's input
    bounds and reference, the stage's part of the `offline:` node (`StageCfg`: excitation, data, model,
    controller, threads) and the seed, less what `unused_keys` says this configuration does not read (the other
    model kind's keys, the other excitation kind's, ...); and the PI gains of the frozen-loop check where it runs
    (`loop.correction_gains`)."""
    cfg = normalize(cfg)
    plant = dataclasses.asdict(cfg.plant)
    plant.pop("name", None)  # the label; `_target_` says which plant
    whole = dataclasses.asdict(cfg.offline)
    offline = {f.name: whole[f.name] for f in dataclasses.fields(StageCfg)}  # not cache_dir: where, not what
    parts: dict[str, Any] = {"plant": plant, "offline": offline, "seed": cfg.seed,
                             "scenario": {"u_min": cfg.scenario.u_min, "u_max": cfg.scenario.u_max,
                                          "reference": dataclasses.asdict(cfg.scenario.reference)}}  # fmt: skip
    for key in unused_keys(cfg):
        *path, last = key.split(".")
        node = parts
        for k in path:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    if "controller" in offline and cfg.offline.controller.max_loop_radius is not None:
        parts["loop_check_gains"] = correction_gains()
    return parts


def config_hash(cfg: TrainOfflineConfig) -> str:
    """Hash of what the offline stage reads (`stage_inputs`) and of the checkpoint format."""
    parts = stage_inputs(cfg) | {"checkpoint_format": checkpoint.FORMAT_VERSION}
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def settings(cfg: TrainOfflineConfig) -> OfflineSettings:
    """What the stage is told of the configuration: its `offline:` node, the seed and the input bounds."""
    bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    return OfflineSettings.of(cfg.offline, bounds, cfg.seed, cfg.log.progress)


def objects(cfg: TrainOfflineConfig) -> tuple[Plant, Reference, OfflineSettings]:
    """The plant (identified at its own `Ts`), the reference and the settings (scalers resolved) of a configuration."""
    cfg = normalize(cfg)
    plant, reference = build.plant(cfg.plant, cfg.plant.Ts, cfg.seed), build.reference(cfg.scenario.reference)
    return plant, reference, resolved(settings(cfg), plant, reference)


def provenance(cfg: TrainOfflineConfig) -> Provenance:
    return Provenance(dataclasses.asdict(normalize(cfg)), config_hash(cfg))


def measured_records(c: DataCfg, key: str = "data") -> list[Record]:
    """The records of `<key>.path`, read with `<key>.columns` / `<key>.Ts` (`key`: the `offline:` node's `data`,
    or validate-model's); a problem is one `ConfigError` line."""
    columns = {k: v for k, v in dataclasses.asdict(c.columns).items() if v is not None}
    try:
        return load_records(Path(c.path).expanduser(), columns or None, c.Ts, c.min_samples)
    except RecordError as exc:
        raise ConfigError(f"{key}.path: {exc}") from exc


def train_configured(cfg: TrainOfflineConfig, out_dir: Path) -> OfflineResult:
    """`train-offline`: run the stage; checkpoints go to `out_dir` and to the cache folder of the hash.

    With `offline.data.path`, the plant model alone from the measured records, into `out_dir` only (a file's
    content is not in the hash, so it is not cached). A case's `Ts` (`case=...`, a preset's) is the period the
    stage is identified at, as in a run (`at_offline_period`): the same stage and hash as run-online's. It
    trains under the cache lock a Case 3 run takes (`load_or_train`): started beside a run (or another
    train-offline) that trains the same stage, it waits for it and then reuses its checkpoints, copied to
    `out_dir`."""
    cfg = at_offline_period(cfg)
    validate(cfg)
    if cfg.offline.data.path:
        return train_records(
            measured_records(cfg.offline.data, "offline.data"), settings(cfg), out_dir, provenance(cfg)
        )
    parts = objects(cfg)  # a setting the stage refuses is refused before the cache folder is made
    artifacts.check_writable(Path(cfg.offline.cache_dir).expanduser())
    with FileLock(str(_lock_path(cfg))):
        cached = load_cached(cfg)
        if cached is None:
            return _train_and_cache(cfg, parts, out_dir)
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        for f in sorted(cached.cache_dir.iterdir()):
            if f.is_file():
                shutil.copy2(f, Path(out_dir) / f.name)
        log.info("offline stage: the cache holds this stage (hash %s, trained by another run); its checkpoints are "
                 "copied to %s", cached.config_hash, out_dir)  # fmt: skip
        return cached


def _lock_path(cfg: TrainOfflineConfig) -> Path:
    """The lock file that serialises the writers of the cache entry of `cfg`."""
    return Path(cfg.offline.cache_dir).expanduser() / f".{config_hash(cfg)}.lock"


def _train_and_cache(cfg: TrainOfflineConfig, parts: tuple[Plant, Reference, OfflineSettings],
                     out_dir: Path) -> OfflineResult:  # fmt: skip
    """Train the stage of `cfg` (at its offline period, validated; `parts`: its `objects`) into `out_dir` and
    its cache entry; under the entry's lock."""
    plant, reference, s = parts
    prov = provenance(cfg)
    cache = Path(cfg.offline.cache_dir).expanduser() / prov.config_hash
    result = train(plant, reference, s, out_dir, prov)
    artifacts.replace_folder(cache, lambda folder: save(folder, result, prov))  # appears whole or not at all
    return dataclasses.replace(result, cache_dir=cache)


def at_offline_period(cfg: TrainOfflineConfig) -> TrainOfflineConfig:
    """`cfg` with the plant sampled at the stage's period (`controller_period`: the case's `Ts`, else the plant's)
    and no case: what run-online's stage is told (`experiment.offline_config`)."""
    cfg = normalize(cfg)
    return dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, Ts=controller_period(cfg)), case=None)


def load_checkpoints(cfg: TrainOfflineConfig, folder: Path) -> OfflineResult:
    """The offline stage saved in `folder`, checked against `cfg` (structure and configuration hash)."""
    h = config_hash(cfg)
    folder = Path(folder).expanduser().resolve()
    plant, _, s = objects(cfg)
    ctrl = build.fuzzy_controller(s.controller, s.model.S_u, s.model.S_y, s.u_bounds)
    files = {kind: folder / f"{kind}.pt" for kind in (PLANT_MODEL, CONTROLLER)}
    # what the configuration fixes of the model's structure (the polynomial's terms come from the data)
    ck_m = checkpoint.load(files[PLANT_MODEL], PLANT_MODEL, kind_of(s.model.kind).expected_structure(s.model), h)
    model = kinds.rebuild(ck_m, str(files[PLANT_MODEL]))
    ck_c = checkpoint.load(files[CONTROLLER], CONTROLLER, ctrl.structure(), h)
    mfile = folder / "metrics.json"
    if mfile.exists() and not mfile.is_file():
        raise checkpoint.CheckpointError(f"{mfile} is not a file")
    try:
        metrics = json.loads(mfile.read_text()) if mfile.is_file() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise checkpoint.CheckpointError(f"{mfile} is unreadable or corrupt: {exc}") from exc
    if not isinstance(metrics, dict):
        kind = JSON_KINDS.get(type(metrics), type(metrics).__name__)
        raise checkpoint.CheckpointError(f"{mfile} is corrupt: a JSON {kind}, not an object")
    if metrics.get("interrupted"):
        raise checkpoint.CheckpointError(f"{folder} holds an interrupted train-offline (a partial stage): train again")
    if "model" not in metrics or "controller_structure" not in metrics:  # bare checkpoints: their own metrics
        metrics = {"model": ck_m["metrics"], "controller_structure": ck_c["metrics"]}
    for key, part in (("one_step_rmse", "model"), ("b0", "controller_structure")):
        section = metrics.get(part)
        if not isinstance(section, dict):
            raise checkpoint.CheckpointError(f"{mfile} is corrupt: {part} is {section!r}, not an object")
        value = section.get(key)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise checkpoint.CheckpointError(f"{folder}: the metrics lack a positive {part}.{key} (got {value!r})")
    echo = metrics["model"].get("echo")
    try:
        _ = Echo.from_dict(echo) if echo is not None else None
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"{mfile} is corrupt: model.echo is {echo!r} ({exc})") from exc
    model = checkpoint.restore(model, ck_m, str(files[PLANT_MODEL]))
    ctrl = checkpoint.restore(ctrl, ck_c, str(files[CONTROLLER]))
    return OfflineResult(model, ctrl, metrics, folder, h, plant.Ts)


def load_cached(cfg: TrainOfflineConfig) -> OfflineResult | None:
    """The checkpoints of this exact offline configuration from the cache, or None when absent.

    An entry that is there but unusable (truncated, corrupt, partial, not a folder) is moved aside to
    `<hash>.bad-<time>` (kept for inspection, not deleted) and reported; the caller then trains anew."""
    cache = Path(cfg.offline.cache_dir).expanduser() / config_hash(cfg)
    if not cache.exists() and not cache.is_symlink():
        return None
    try:
        if not cache.is_dir():
            raise checkpoint.CheckpointError(f"{cache} is not a folder")
        return load_checkpoints(cfg, cache)
    except checkpoint.CheckpointError as exc:
        aside = cache.with_name(f"{cache.name}.bad-{time.strftime('%Y%m%d-%H%M%S')}")
        os.replace(cache, aside)
        log.warning("offline stage: the cache entry was unusable (%s); moved to %s, training again", exc, aside)
        return None


def load_or_train(cfg: TrainOfflineConfig, out_dir: Path) -> OfflineResult:
    """The cached offline stage of this configuration, trained first when it is not there.

    A lock file in the cache folder makes concurrent runs that need the same
    stage wait for the one that trains it, then reuse its checkpoints.
    """
    cache_root = Path(cfg.offline.cache_dir).expanduser()
    artifacts.check_writable(cache_root)
    with FileLock(str(_lock_path(cfg))):
        cached = load_cached(cfg)
        if cached is not None:
            log.info("offline stage: reusing %s", cached.cache_dir.resolve())
            return cached
        log.info("offline stage: no cached checkpoints for hash %s; training", config_hash(cfg))
        cfg = at_offline_period(cfg)
        validate(cfg)
        return _train_and_cache(cfg, objects(cfg), out_dir)
