"""Writing run results: atomically, so a crash never leaves a half-written file."""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, or does not fit what asks for it (`narmax_ctrl.checkpoint`)."""


def _atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """Write through a temporary file in the same folder, then rename over `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def json_safe(value: Any) -> Any:
    """`value` with every float that is not finite (a diverged free run's NRMSE) as None: JSON has no inf."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data: dict[str, Any]) -> Path:
    """`data` as JSON (non-finite numbers as null, `json_safe`), atomically."""
    text = json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n"
    return _atomic(path, lambda p: p.write_text(text))


def write_outputs(out_dir: Path, metrics: dict[str, Any], writers: dict[str, Callable[[], Any]]) -> None:
    """`metrics.json` first (small: it survives a nearly full disk), then each larger output; one that fails
    (a full disk) is skipped, listed in `metrics.json` as `unwritten`, and reported at the end as one
    `OSError` after the others were tried."""
    write_json(out_dir / "metrics.json", metrics)
    failed = {}
    for name, write in writers.items():
        try:
            write()
        except OSError as exc:
            failed[name] = exc.strerror or str(exc)
    if failed:
        write_json(out_dir / "metrics.json", metrics | {"unwritten": sorted(failed)})
        first = next(iter(failed.values()))
        code = errno.ENOSPC if "space" in first.lower() else errno.EIO
        raise OSError(code, f"{', '.join(failed)} could not be written in {out_dir} ({first}); metrics.json is kept")


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    def write(p: Path) -> None:
        with open(p, "wb") as f:
            np.savez_compressed(f, **arrays)

    return _atomic(path, write)


def replace_folder(folder: Path, fill: Callable[[Path], None]) -> Path:
    """Fill a temporary sibling folder, then rename it to `folder`.

    An old `folder` is renamed aside before the new one moves in and deleted only after, so a kill at
    any moment leaves either the old entry or the new one (or, between the two renames, the old one
    hidden as `.<name>.old`). Hidden siblings left by a killed write are removed first; call it under
    the lock that serialises writers of `folder`.
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    for stale in folder.parent.glob(f".{folder.name}.*"):
        if stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        fill(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = folder.with_name(f".{folder.name}.old")
    if folder.exists():
        os.replace(folder, old)
    os.replace(tmp, folder)
    shutil.rmtree(old, ignore_errors=True)
    return folder


#: the note a refused run leaves in its folder (its configuration and why), in place of results
REFUSED = "refused.txt"


def open_error(path: Path) -> OSError | None:
    """Why `path` is not a file that opens for reading, or None: `FileNotFoundError` (absent),
    `IsADirectoryError` (a folder or another non-file, never opened), else the OS's error (permission denied)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return IsADirectoryError(errno.EISDIR, "not a file", str(path))
        with open(path, "rb"):
            return None
    except OSError as exc:
        return exc


def check_creatable(folder: Path) -> None:
    """Fail when `folder` could not be created and written, creating nothing: its nearest existing ancestor
    must be a writable folder (or `folder` itself, when it exists)."""
    folder = Path(folder).expanduser().absolute()
    existing = next(p for p in (folder, *folder.parents) if p.exists())
    if not existing.is_dir():
        raise PermissionError(f"folder {folder} cannot be written: {existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(f"folder {folder} cannot be written: {existing} is not writable")


def check_writable(folder: Path) -> None:
    """Fail before any work when results could not be saved."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise PermissionError(f"folder {folder.resolve()} cannot be written: {exc.strerror}") from exc
