"""TensorBoard output: one tag vocabulary, written after the timed loop.

Tags are grouped by their prefix (`online/...`, `ctrl/...`, `figures/...`);
hparams go into the run's own folder (`run_name="."`), not a timestamped
sub-run, so a sweep shows one HParams session per job.
"""

from __future__ import annotations

import io
import math
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from PIL import Image
from tensorboard.compat.proto.summary_pb2 import Summary
from torch.utils.tensorboard import SummaryWriter

from .closed_loop import Trajectory
from .plots import PNG_COMPRESS_LEVEL

ONLINE = "online"
CTRL = "ctrl"
FIGURES = "figures"
OFFLINE = "offline"
LAYOUT = {
    ONLINE: {
        "output vs reference": ["Multiline", [f"{ONLINE}/y", f"{ONLINE}/r"]],
        "input (applied vs requested)": ["Multiline", [f"{ONLINE}/u", f"{ONLINE}/u_raw"]],
    }
}


def flatten(cfg: Any, prefix: str = "") -> dict[str, Any]:
    """A dataclass tree as `{"plant.Ts": 1e-4, ...}` with values TensorBoard accepts."""
    tree = asdict(cfg) if is_dataclass(cfg) else cfg
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out |= flatten(value, name + ".")
        elif isinstance(value, bool | int | float | str):
            out[name] = value
        else:
            out[name] = str(value)
    return out


def write_run(
    log_dir: Path,
    traj: Trajectory,
    metrics: dict[str, Any],
    hparams: dict[str, Any],
    figures: dict[str, Figure],
    every: int,
) -> None:
    """Decimated signals (every `every`-th reporting sample), figures, hparams with final metrics."""
    with SummaryWriter(log_dir=str(log_dir)) as w:
        w.add_custom_scalars(LAYOUT)
        arrays = traj.arrays()
        for j in range(every - 1, traj.n_valid, every):
            step = j + 1  # reporting sample index, t = step * report_dt
            for name in ("y", "r", "e", "u", "u_raw"):
                w.add_scalar(f"{ONLINE}/{name}", float(arrays[name][j]), step)
            for name in traj.state_names:
                w.add_scalar(f"{ONLINE}/{name}", float(arrays[f"x_{name}"][j]), step)
            for name in traj.signal_names:
                w.add_scalar(f"{CTRL}/{name}", float(arrays[f"ctrl_{name}"][j]), step)
        for tag, fig in figures.items():
            w.add_figure(f"{FIGURES}/{tag}", fig, close=False)
        scalars = {
            f"hparam/{k}": (float(v) if v is not None else math.nan)
            for k, v in metrics.items()
            if isinstance(v, int | float | type(None))  # bools count as 0/1
        }
        w.add_hparams(hparams, scalars, run_name=".")


def image_summary(tag: str, image: np.ndarray) -> Summary:
    """What `SummaryWriter.add_image(tag, image, dataformats="HWC")` writes for a `(height, width, channels)`
    uint8 image (the same pixels), its PNG encoded at `plots.PNG_COMPRESS_LEVEL`."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    h, w, c = image.shape
    png = Summary.Image(height=h, width=w, colorspace=c, encoded_image_string=buf.getvalue())
    return Summary(value=[Summary.Value(tag=tag, image=png)])


def write_offline(log_dir: Path, results: dict[str, Any], images: dict[str, np.ndarray], hparams: dict[str, Any],
                  metrics: dict[str, Any] | None) -> None:  # fmt: skip
    """Per-epoch losses, fitness per PSO iteration (best and spread), the figures (rendered RGBA images,
    `plots.render`), hparams."""
    with SummaryWriter(log_dir=str(log_dir)) as w:
        for name, res in results.items():
            for epoch, loss in enumerate(res.epoch_losses):
                w.add_scalar(f"{OFFLINE}/{name}/loss_train", loss, epoch)
            for h in res.history:
                for key in ("best_fitness", "mean_fitness", "min_fitness", "max_fitness", "std_fitness"):
                    w.add_scalar(f"{OFFLINE}/{name}/pso/{key}", h[key], h["iteration"])
        for tag, image in images.items():
            w.file_writer.add_summary(image_summary(f"{FIGURES}/{tag}", image[..., :3]))
        if metrics is not None:  # a finished stage
            keys = ("one_step_nrmse", "free_run_nrmse", "fit_percent", "sum_abs_emod_test", "controller_fit_rmse",
                    "fit_s")  # fmt: skip
            w.add_hparams(hparams, {f"hparam/{k}": float(metrics[k]) for k in keys if k in metrics}, run_name=".")
