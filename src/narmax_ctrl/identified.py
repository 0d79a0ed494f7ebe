"""A plant model identified from arrays, for a notebook: fit, simulate, predict, describe, validate, control.

`identify(u, y, Ts)` runs the measured-record stage (`offline.measured.train_records`: the polynomial NARMAX
model's structure by blocked cross-validation, the echo looked for in the record) on one record made of
the arrays, and returns an `IdentifiedModel`: the model with its sampling period and the echo it carries.
Index convention as everywhere: `y[k]` is the output sampled at `t_{k+1}`, the first that `u[k]` affects.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import arguments as arg
from . import assess, data, models
from .correlation import DEFAULT_MAX_LAG
from .echo import Echo
from .models import NarxPlant, PlantModel, PolyNarx
from .models.polynomial import features
from .offline.measured import train_records
from .offline.outputs import OfflineResult
from .offline.prepare import folder_argument
from .offline.settings import OfflineSettings
from .plants import Plant
from .records import Record

#: the free run's divergence bound of `validate` (x the identification record's output range), validate-model's
DIVERGENCE_BOUND = 10.0


def record_arrays(u: Any, y: Any, Ts: Any, min_samples: int) -> tuple[np.ndarray, np.ndarray, float]:
    """`u`, `y` as 1-D finite float arrays of equal length (at least `min_samples`), `Ts` a period > 0."""
    u, y = arg.array(u, "u", min_size=min_samples), arg.array(y, "y", min_size=min_samples)
    if u.size != y.size:
        raise ValueError(f"u and y must have the same length (got {u.size} and {y.size})")
    return u, y, arg.positive(Ts, "Ts")


def identify(u: Any, y: Any, Ts: float, settings: OfflineSettings | None = None, out_dir: str | Path | None = None,
             name: str = "arrays") -> IdentifiedModel:  # fmt: skip
    """The plant model of the record `u`, `y` sampled every `Ts` seconds, as `train-offline offline.data.path=...`
    identifies it (`settings`: its `model` and `data` parts; default `OfflineSettings()`). The checkpoint,
    metrics and figures go to `out_dir` (default: a new temporary folder)."""
    settings = arg.instance(settings, "settings", OfflineSettings | None, "an OfflineSettings or None")
    settings = settings or OfflineSettings(progress=False)
    u, y, Ts = record_arrays(u, y, Ts, settings.data.min_samples)
    folder = Path(tempfile.mkdtemp(prefix="narmax-identify-")) if out_dir is None else folder_argument(out_dir)
    result = train_records([Record(u, y, Ts, arg.instance(name, "name", str, "a str"))], settings, folder)
    return IdentifiedModel.from_offline(result)


def record_period(folder: Path) -> float:
    """The period of the record a train-offline folder's model was identified on (its `metrics.json`)."""
    path = folder / "metrics.json"
    try:
        return float(json.loads(path.read_text())["records"][0]["Ts"])
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        raise ValueError(f"Ts: {path} names no record period; give Ts, the model's sampling period [s]") from None


@dataclass
class IdentifiedModel:
    """A plant model (`PolyNarx` or `NarxPlant`, one step `y_k` from its lags) at the period `Ts`, carrying
    the plant's echo where one was found (`echo`: the model then describes the undelayed output)."""

    model: PlantModel
    Ts: float
    echo: Echo | None = None
    #: what the identification measured (`metrics.json`'s model part), where known
    metrics: dict[str, Any] = field(default_factory=dict)
    #: the run folder with its checkpoint (`plant_model.pt`), where it has one
    folder: Path | None = None

    def __post_init__(self) -> None:
        arg.instance(self.model, "model", NarxPlant | PolyNarx, "a plant model (PolyNarx or NarxPlant)")
        self.Ts = arg.positive(self.Ts, "Ts")
        arg.instance(self.echo, "echo", Echo | None, "an Echo or None")

    @classmethod
    def from_offline(cls, result: OfflineResult) -> IdentifiedModel:
        """The plant model of an offline stage (`train_offline`'s or `identify`'s result)."""
        arg.instance(result, "result", OfflineResult, "an OfflineResult")
        model = dict(result.metrics.get("model", {}))
        return cls(result.model.double(), result.Ts, result.echo, model, Path(result.cache_dir))

    @classmethod
    def load(cls, folder: str | Path, Ts: float | None = None) -> IdentifiedModel:
        """The plant model of a train-offline run folder (its `plant_model.pt`), as `validate-model` reads it;
        at the period `Ts` (default: its echo's, else its record's in `metrics.json`)."""
        folder = folder_argument(folder, "folder")
        model, echo = assess.load_model(folder)
        if Ts is None:
            Ts = echo.Ts if echo is not None else record_period(folder)
        rng = assess.identification_range(folder)
        return cls(model, Ts, echo, {"identification_range": rng} if rng else {}, folder)

    # -- what it is ------------------------------------------------------------------------------------
    @property
    def max_lag(self) -> int:
        """The longest lag of the model (its echo's reach not included)."""
        return max(*self.model.u_lags, *self.model.y_lags)

    def terms(self) -> list[tuple[str, float]]:
        """The polynomial's process terms and their coefficients in plant units, `("y(k-1)", 0.8)`, in the
        order of the model's `theta` (`y_k = sum coefficient * term`, the noise terms and the echo apart)."""
        m = self.model
        if not isinstance(m, PolyNarx):
            raise TypeError("terms: a network plant model (NarxPlant) has no terms (model.kind=polynomial has)")
        scale = np.r_[np.full(len(m.u_lags), m.S_u), np.full(len(m.y_lags), m.S_y)]
        theta = m.theta.detach().double().numpy()
        return [(name, float(th * np.prod(scale[t]) / m.S_y)) for name, th, t in zip(m.describe(), theta, m.terms,
                                                                                     strict=True)]  # fmt: skip

    def describe(self) -> str:
        """The model as one equation in words: `y(k) = 0.8 y(k-1) + 0.5 u(k)`, its noise part and echo named."""
        if not isinstance(self.model, PolyNarx):
            m = self.model
            return (f"y(k) = a {len(m.u_lags) + len(m.y_lags)}-{m.hidden.out_features}-1 {m.activation} network of "
                    f"u lags {list(m.u_lags)} and y lags {list(m.y_lags)}")  # fmt: skip
        parts = [f"{'-' if c < 0 else '+'} {abs(c):.6g}" + ("" if name == "1" else f" {name}")
                 for name, c in self.terms()]  # fmt: skip
        eq = "y(k) = " + " ".join(parts).removeprefix("+ ")
        if self.model.noise_lags:
            eq += f" + noise terms e(k-j), j in {list(self.model.noise_lags)}"
        if self.echo is not None:
            eq += f" + {self.echo.zeta:.4g} y(t - tau(t)) (the echo)"
        return eq

    # -- what it predicts ---------------------------------------------------------------------------------
    def simulate(self, u: Any) -> np.ndarray:
        """The free run (30) of the model from rest (every output and input before `u[0]` zero): `y[k]` for
        each `u[k]`, the model fed its own past outputs."""
        u = arg.array(u, "u")
        pad = self.max_lag + (0 if self.echo is None else self.echo.span)
        up = np.r_[np.zeros(pad), u]
        with np.errstate(all="ignore"):
            w = self.model.free_run(up, np.zeros(self.max_lag))[self.max_lag :]
        if self.echo is None:
            return w[pad - self.max_lag :]
        rows = np.arange(self.max_lag, up.size)
        t = (np.arange(up.size) + 1 - pad) * self.Ts  # the first input, u[0], is held from t = 0
        return self.echo.outputs(w, np.zeros(up.size), t, rows, free=True)[pad - self.max_lag :]

    def predict(self, u: Any, y: Any) -> np.ndarray:
        """One-step-ahead predictions (28) of the measured `y` from the measured past (`u`, `y` as a record
        starting at `t = 0`); NaN for the first samples, whose lags reach before the record."""
        rec = Record(*record_arrays(u, y, self.Ts, 2), name="arrays")
        k, one, _ = assess.predictions(self.model, self.echo, rec, data.Lags(self.model.u_lags, self.model.y_lags))
        out = np.full(rec.n_samples, np.nan)
        out[k] = one
        return out

    def validate(self, u: Any, y: Any, max_lag: int = DEFAULT_MAX_LAG,
                 divergence_bound: float = DIVERGENCE_BOUND) -> dict[str, Any]:  # fmt: skip
        """What `validate-model` reports on the record `u`, `y`: free-run and one-step NRMSE and fit %, the
        correlation tests of the residuals, where the free run diverged, the extrapolation fractions."""
        rec = Record(*record_arrays(u, y, self.Ts, 2), name="arrays")
        max_lag = arg.integer(max_lag, "max_lag", 1)
        bound = arg.positive(divergence_bound, "divergence_bound")
        seen = self.metrics.get("identification_range")
        rep = assess.report(self.model, self.echo, [rec], seen, max_lag, bound)
        return {k: v for k, v in rep.items() if not k.startswith("_")}

    def as_plant(self) -> ModelPlant:
        """The model as a `Plant` (its free run, one period a step), for `run_closed_loop`."""
        return ModelPlant(self)


class ModelPlant(Plant):
    """An identified model stepped as a plant: `step(u)` is one period of its free run (30) from rest."""

    state_names = ("y",)

    def __init__(self, identified: IdentifiedModel) -> None:
        super().__init__(arg.instance(identified, "identified", IdentifiedModel, "an IdentifiedModel").Ts)
        m = identified.model
        self.identified, self.echo = identified, identified.echo
        self.u_lags, self.y_lags, self.S_u, self.S_y = m.u_lags, m.y_lags, m.S_u, m.S_y
        self._history = max(*m.u_lags, *m.y_lags) + (0 if self.echo is None else self.echo.span) + 1
        if isinstance(m, PolyNarx):
            theta = m.theta.detach().double().numpy()
            self._core = lambda x: float(features(x, m.index) @ theta) / m.S_y
        else:
            self._core = lambda x: float(models.one_step(m, x[None], np.zeros(1))[0])
        self.reset()

    @property
    def t(self) -> float:
        return self._k * self.Ts

    @property
    def state(self) -> tuple[float]:
        return (self._y[-1],)

    def reset(self) -> float:
        self._k = 0
        n = self._history
        self._u, self._w, self._y = [0.0] * n, [0.0] * n, [0.0] * n  # newest last
        return 0.0

    def step(self, u: float) -> float:
        self._u.append(float(u))
        x = np.array([self.S_u * self._u[-1 - i] for i in self.u_lags] + [self.S_y * self._w[-j] for j in self.y_lags])
        w = self._core(x)
        y = w
        if self.echo is not None:
            j, f = (float(v) for v in self.echo.taps((self._k + 1) * self.Ts))
            z, j = self.echo.zeta, int(j)
            if j == 0:
                y = (w + z * f * self._y[-1]) / (1.0 - z * (1.0 - f))
            else:
                y = w + z * ((1.0 - f) * self._y[-j] + f * self._y[-j - 1])
        self._w.append(w)
        self._y.append(y if math.isfinite(y) else math.nan)
        for h in (self._u, self._w, self._y):
            del h[0]
        self._k += 1
        return y
