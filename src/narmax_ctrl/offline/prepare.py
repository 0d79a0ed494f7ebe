"""What the offline stage settles before any simulation: its settings resolved and checked, the output folder, the
threads."""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

from .. import arguments as arg
from .. import build, data, rlo
from ..config import ConfigError, check_controller, check_model
from ..config.rules import under
from ..models.kinds import kind_of
from ..plants import Plant
from ..signals import Reference
from . import scales
from .identification import reference_period
from .settings import OfflineSettings


def resolved(settings: OfflineSettings, plant: Plant, reference: Reference) -> OfflineSettings:
    """The settings with the model's scalers filled in from the plant's scales (`scales`)."""
    r = reference_period(reference, plant.Ts, settings.excitation.n_samples)
    check_kind(settings)
    model = scales.model_scalers(settings.model, scales.scales(plant, r, settings.u_bounds))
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
