"""Checkpoints of trained models: tensors and plain Python only, so `torch.load(weights_only=True)` reads them.

A checkpoint holds `format_version`, `kind` (`"plant_model"` or
`"controller"`), the model's `structure` (lags, width, rules, scalers...),
`state_dict` (float64), the offline `config` that produced it, its `config_hash`
(everything the offline stage depends on), the package version, and the
training metrics. Written atomically (temporary file + rename).
"""

from __future__ import annotations

import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ._version import __version__
from .artifacts import CheckpointError, _atomic, open_error

#: the plant-model kind of a recorded structure that names none (a network's)
DEFAULT_KIND = "network"

FORMAT_VERSION = 1


def save(
    path: Path,
    kind: str,
    model: nn.Module,
    structure: dict[str, Any],
    config: dict[str, Any],
    config_hash: str,
    metrics: dict[str, Any] | None = None,
) -> Path:
    payload = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "structure": structure,
        "state_dict": {k: v.detach().to(torch.float64).cpu() for k, v in model.state_dict().items()},
        "config": config,
        "config_hash": config_hash,
        "version": __version__,
        "metrics": metrics or {},
    }
    return _atomic(Path(path), lambda p: torch.save(payload, p))


def _refusal(exc: Exception) -> str:
    """What torch's weights-only unpickler refused, without its advice to load the file unsafely."""
    found = re.search(r"WeightsUnpickler error: (.*?)(?: was not an allowed global|\. |\n|$)", str(exc))
    return found.group(1) if found else type(exc).__name__


def load(path: Path, kind: str, structure: dict[str, Any] | None = None, config_hash: str | None = None) -> dict:
    """Read and check a checkpoint; raises `CheckpointError` with what is wrong and where."""
    path = Path(path).expanduser().resolve()
    err = open_error(path)
    if isinstance(err, FileNotFoundError | IsADirectoryError):
        raise CheckpointError(f"no checkpoint at {path}")
    if err is not None:  # permission denied (the file's mode or a folder's), an I/O error: not a bad checkpoint
        raise CheckpointError(f"{path} cannot be read: {err.strerror or err}")
    if not zipfile.is_zipfile(path):  # `save` writes torch's zip format; anything else is not one of ours
        raise CheckpointError(f"{path} is truncated or not a checkpoint (not a zip archive)")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{path} holds objects other than tensors and plain data and was refused: {_refusal(exc)}"
        ) from exc
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError) as exc:
        raise CheckpointError(f"{path} is truncated or not a checkpoint: {str(exc).splitlines()[0]}") from exc
    if not isinstance(ck, dict) or ck.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path} is not a narmax-ctrl checkpoint of format {FORMAT_VERSION}")
    if ck.get("kind") != kind:
        raise CheckpointError(f"{path} holds a {ck.get('kind')!r}, not a {kind!r}")
    if structure is not None:
        recorded = {"kind": DEFAULT_KIND, **ck["structure"]}  # a network's structure names no kind
        for key, want in structure.items():
            have = recorded.get(key)
            if have != want:
                raise CheckpointError(f"{path} was trained with {key} = {have}, but the config asks for {want}")
    if (ck.get("metrics") or {}).get("interrupted"):
        raise CheckpointError(f"{path} is from an interrupted train-offline (a partial stage): train it again")
    if config_hash is not None and ck.get("config_hash") != config_hash:
        raise CheckpointError(
            f"{path} was made by another offline configuration (hash {ck.get('config_hash')}, "
            f"expected {config_hash}): retrain with train-offline or point to the matching checkpoint"
        )
    return ck


def restore(model: nn.Module, ck: dict, where: str = "the checkpoint") -> nn.Module:
    """Load the checkpoint's weights into `model` (keeping the model's dtype), checked whole first:
    the same tensors and shapes, floating point, finite."""
    sd, want = ck.get("state_dict"), model.state_dict()
    if not isinstance(sd, dict) or set(sd) != set(want):
        have = sorted(sd) if isinstance(sd, dict) else type(sd).__name__
        raise CheckpointError(f"{where} holds the weights {have}, but the model has {sorted(want)}")
    for k, v in sd.items():
        if not (torch.is_tensor(v) and v.is_floating_point()):
            raise CheckpointError(f"{where}: weight {k} is not a floating-point tensor")
        if v.shape != want[k].shape:
            raise CheckpointError(f"{where}: weight {k} has shape {tuple(v.shape)}, the model {tuple(want[k].shape)}")
        if not bool(torch.isfinite(v).all()):
            raise CheckpointError(f"{where}: weight {k} is not finite")
    dtype = next(model.parameters()).dtype
    model.load_state_dict({k: v.to(dtype) for k, v in sd.items()})
    return model
