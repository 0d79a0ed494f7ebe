"""`validate-model` without Hydra: an identified plant model against measured records.

The model comes from a train-offline folder (`plant_model.pt`, its structure read from the checkpoint);
every record is predicted one step ahead (28) and in free run (30, restarted from measured outputs at each
record), and `validation.validation_report` gives NRMSE, fit % and the correlation tests of the one-step
residuals. Writes `validation.json`, `figures/correlation.png` and `figures/model_fit.png`.

Where the free run leaves the identification record's output range widened by `divergence_bound` (or is
not finite), one warning line gives the sample and value and `validation.json` has them under
`free_run_diverged_at` (null otherwise); the free-run NRMSE is then null. Validation is a report: the
command still exits 0. Where the record's input or output leaves the identification record's range
(amplitude or rate), one warning line gives the fraction of samples outside (`extrapolation`).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from . import artifacts, checkpoint, correlation, data, models, plots, validation
from .config import ConfigError, ValidateModelConfig, offline_folder, validate
from .echo import Echo
from .models import PlantModel, kinds
from .offline.cache import measured_records
from .offline.outputs import PLANT_MODEL
from .records import TS_REL_TOL, Record

log = logging.getLogger(__name__)


def load_model(folder: Path) -> tuple[PlantModel, Echo | None]:
    """The plant model of a train-offline folder, built from the structure its checkpoint records, and the
    echo it carries (`model.echo`), if any."""
    model, echo, _ = load_model_period(folder)
    return model, echo


def load_model_period(folder: Path) -> tuple[PlantModel, Echo | None, float | None]:
    """`load_model`, and the sampling period [s] the model was identified at (`model_period`)."""
    path = Path(folder).expanduser() / f"{PLANT_MODEL}.pt"
    ck = checkpoint.load(path, PLANT_MODEL)
    echo = (ck.get("metrics") or {}).get("echo")
    try:
        echo = Echo.from_dict(echo) if echo else None
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"{path}: its echo is corrupt ({exc})") from exc
    model = checkpoint.restore(kinds.rebuild(ck, str(path)), ck, str(path)).double()
    return model, echo, model_period(ck, echo)


def model_period(ck: dict[str, Any], echo: Echo | None = None) -> float | None:
    """The period a plant model's checkpoint was identified at: its own record of it, else the one its
    configuration fixes (the plant's, for a simulated stage; `offline.data.Ts`, for records), else its echo's;
    None when none of them says."""
    config = ck.get("config") if isinstance(ck.get("config"), dict) else {}
    offline = config.get("offline") if isinstance(config.get("offline"), dict) else {}
    data, plant = offline.get("data") or {}, config.get("plant") or {}
    fixed = data.get("Ts") if isinstance(data, dict) and data.get("path") else (plant or {}).get("Ts")
    for Ts in ((ck.get("metrics") or {}).get("Ts"), fixed, echo.Ts if echo is not None else None):
        if isinstance(Ts, int | float) and not isinstance(Ts, bool) and math.isfinite(Ts) and Ts > 0:
            return float(Ts)
    return None


def identification_range(folder: Path) -> dict[str, Any] | None:
    """The ranges of the record the model of a train-offline folder was identified on
    (`validation.record_range`), where its checkpoint records them."""
    ck = checkpoint.load(Path(folder).expanduser() / f"{PLANT_MODEL}.pt", PLANT_MODEL)
    return (ck.get("metrics") or {}).get("identification_range")


def predictions(model: PlantModel, echo: Echo | None, rec: Record, lags: data.Lags) -> tuple[np.ndarray, ...]:
    """The rows of `rec` the model predicts, their one-step and free-run predictions. With an echo, the model
    runs on the record's undelayed output, the record taken to start with the plant (`y_k` at `t_{k+1}`),
    and its first samples, whose echo reaches before the record, are left out."""
    m, n0 = lags.max_lag, 0 if echo is None else echo.span
    u, y = rec.u[n0:], rec.y if echo is None else echo.remove(rec.y, (np.arange(len(rec.y)) + 1) * rec.Ts)[n0:]
    X, _, k = data.regressors(u, y, lags, model.S_u, model.S_y)
    one, free = models.one_step(model, X, y[k]), model.free_run(u, y[:m])[m:]
    if echo is None:
        return k, one, free
    k, t = k + n0, (np.arange(len(rec.y)) + 1) * rec.Ts
    return k, echo.outputs(one, rec.y, t, k, free=False), echo.outputs(free, rec.y, t, k, free=True)


def report(model: PlantModel, echo: Echo | None, records: list[Record], seen: dict[str, Any] | None,
           max_lag: int, divergence_bound: float, model_Ts: float | None = None,
           where: str = "the model") -> dict[str, Any]:  # fmt: skip
    """What `validate-model` reports of `model` (carrying `echo`, identified at the period `model_Ts`, where
    known; `where`: the model, for the message) on `records`: `validation.validation_report`
    on all of them, `free_run_diverged_at` and `extrapolation` (against `seen`, the identification record's
    `validation.record_range`, where known), and the one-step and free-run predictions under `_one_step`,
    `_free_run` (with the measured `_u`, `_y` they align with)."""
    lags = data.Lags(model.u_lags, model.y_lags)
    reach = lags.max_lag + (0 if echo is None else echo.span)
    u, y, one, free = [], [], [], []
    for rec in records:
        if len(rec.u) <= reach + max_lag:
            raise ConfigError(f"offline.data.path: record {rec.name} has {len(rec.u)} samples, too few for the model's "
                              f"lags ({reach}, its echo's included) and the correlation tests (max_lag = "
                              f"{max_lag})")  # fmt: skip
        model_Ts = echo.Ts if model_Ts is None and echo is not None else model_Ts
        if model_Ts is not None and not math.isclose(rec.Ts, model_Ts, rel_tol=TS_REL_TOL):
            raise ConfigError(f"offline.data.path: record {rec.name} is sampled at {rec.Ts:g} s, {where} at "
                              f"{model_Ts:g} s: a model predicts at its own period only (resample the record, or "
                              "identify a model at this period)")  # fmt: skip
        k, one_r, free_r = predictions(model, echo, rec, lags)
        one.append(one_r)
        free.append(free_r)
        u.append(rec.u[k])
        y.append(rec.y[k])
    u_all, y_all, one_all, free_all = (np.concatenate(v) for v in (u, y, one, free))
    extrapolated = validation.extrapolation(u_all, y_all, seen) if seen else None
    y_lo, y_hi = seen["y"] if seen else (float(y_all.min()), float(y_all.max()))
    mid, span = 0.5 * (y_lo + y_hi), (y_hi - y_lo) or 1.0
    bound = (mid - divergence_bound * span, mid + divergence_bound * span)
    diverged = validation.divergence(free_all, bound)
    with np.errstate(all="ignore"):
        out = validation.validation_report(u_all, y_all, free_all, one_all, max_lag, models.residuals(model))
    out["free_run_diverged_at"] = diverged
    out["extrapolation"] = extrapolated
    out["records"] = [{"name": r.name, "n_samples": len(r.u), "Ts": r.Ts} for r in records]
    return out | {"_u": u_all, "_y": y_all, "_one_step": one_all, "_free_run": free_all}


def validate_model(cfg: ValidateModelConfig, out_dir: Path) -> dict[str, Any]:
    """Validate the model of `cfg.offline_dir` on the records of `cfg.offline.data`; the report (also written)."""
    validate(cfg)
    folder = offline_folder(cfg.offline_dir)
    artifacts.check_writable(out_dir)
    model, echo, model_Ts = load_model_period(folder)
    records = measured_records(cfg.offline.data, "offline.data")
    rep = report(model, echo, records, identification_range(folder), cfg.max_lag, cfg.divergence_bound, model_Ts,
                 f"the model of {folder}")  # fmt: skip
    y_all, one_all, free_all = rep.pop("_y"), rep.pop("_one_step"), rep.pop("_free_run")
    del rep["_u"]
    rep["offline_dir"] = str(Path(cfg.offline_dir).expanduser().resolve())
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    t = np.arange(1, y_all.size + 1) * records[0].Ts
    for name, fig in (("correlation", correlation.correlation_figure(rep)),
                      ("model_fit", plots.model_fit_figure(t, y_all, one_all, free_all))):  # fmt: skip
        fig.savefig(out_dir / "figures" / f"{name}.png", dpi=120)
        plots.close(fig)
    artifacts.write_json(out_dir / "validation.json", validation.report_to_json(rep))
    return rep
