"""Sampling-time analysis (Remark 1, Fig. 1): model error against `Ts`, its corner (CSP), the upper bound (UBSP),
and the closed-loop stability limit of the linear cases against `Ts`.

For each `Ts` of a log grid the plant model is identified exactly as by
`train-offline` (the same excitation *duration* and RLO budget), and the
error of its free run (30) on the held-out test part is recorded. The paper
plots `sum |e_mod|`, but a sum over a fixed duration counts `1/Ts` samples and
so falls with `Ts` whatever the model does; the corner is found on the mean
`|e_mod|` per sample (both are reported).

- **CSP**, the corner: a two-segment least-squares fit of `log sum|e_mod|`
  against `log Ts` (each segment its own line, at least two points each); the
  corner is the break that minimises the total squared residual.
- **UBSP**, the upper bound: the largest grid `Ts` whose error is at most
  `ubsp_factor` (2) times the value at the CSP.
- **Stability limits** (linear cases, the buck converter linearised at a
  steady state): the spectral radius of the sampled closed loop of Case 1
  (eq. (38)) and of the PI, and the largest stable `Ts` by bisection.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import expm

from . import artifacts, build, plots
from .config import ConfigError, TsAnalysisConfig, normalize, validate
from .controllers import DiscretePI
from .models.kinds import kind_of
from .offline import identification_data
from .offline.cache import objects
from .offline.evaluation import test_metrics
from .offline.identification import check_data_size, model_lags, undelayed
from .offline.prepare import thread_limits
from .offline.settings import identification_only
from .plants import BuckConverter

log = logging.getLogger(__name__)

#: the fewest samples identified at any period of the grid, however short excitation_s is
MIN_SAMPLES = 200


def corner(ts: np.ndarray, err: np.ndarray) -> tuple[int, list[tuple[float, float]]]:
    """Index of the corner of `err(ts)` on log-log axes, and the two fitted lines `(slope, intercept)`."""
    x, y = np.log(np.asarray(ts, float)), np.log(np.asarray(err, float))
    if x.size < 4:
        raise ValueError(f"the corner needs at least 4 points (got {x.size})")
    best, fits = (math.inf, 0), []
    for b in range(1, x.size - 2):  # left segment x[:b+1], right segment x[b:] (they share the corner)
        sse, lines = 0.0, []
        for sl in (slice(0, b + 1), slice(b, None)):
            A = np.vstack([x[sl], np.ones(x[sl].size)]).T
            coef, *_ = np.linalg.lstsq(A, y[sl], rcond=None)
            sse += float(np.sum((A @ coef - y[sl]) ** 2))
            lines.append((float(coef[0]), float(coef[1])))
        if sse < best[0]:
            best, fits = (sse, b), lines
    return best[1], fits


def _linearised(plant: BuckConverter, u0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`A`, `B = df/du` at the DC point of `u0`, and the output map `c`, at the nominal load."""
    p = plant.p
    A, b = plant.system(p.R_nom, u0)
    x0 = np.linalg.solve(A, -b)
    B = np.array([-(p.R_M * x0[0] - p.V_in - p.V_D) / p.L, 0.0])
    return A, B, plant.output_map(p.R_nom)


def _zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, B
    E = expm(M * Ts)
    return E[:2, :2], E[:2, 2]


def case1_radius(plant: BuckConverter, Ts: float, K1=(0.0476, 0.9348), K2: float = -426.4969, u0: float = 0.0) -> float:
    """Spectral radius of the sampled loop of eq. (38) as `TSFuzzyIntegral` runs it (r = 0, state `[x_k, I_{k-1}]`):
    `I_k = I_{k-1} + Ts e_k`, `e_k = -c x_k`, `u_k = -K1 x_k - K2 I_k`."""
    A, B, c = _linearised(plant, u0)
    Phi, Gam = _zoh(A, B, Ts)
    K = np.asarray(K1, float)
    L = np.zeros((3, 3))
    L[:2, :2] = Phi + np.outer(Gam, -K + K2 * Ts * c)
    L[:2, 2] = -Gam * K2
    L[2, :2] = -Ts * c
    L[2, 2] = 1.0
    return float(max(abs(np.linalg.eigvals(L))))


#: the shipped PI's gains (`DiscretePI`'s defaults)
PI_GAINS = tuple(inspect.signature(DiscretePI).parameters[k].default for k in ("Kp", "Ki"))


def pi_radius(plant: BuckConverter, Ts: float, Kp: float = PI_GAINS[0], Ki: float = PI_GAINS[1],
              u0: float = 0.0) -> float:  # fmt: skip
    """Spectral radius of the sampled loop of the discrete PI on the measured output (delay term left out)."""
    A, B, c = _linearised(plant, u0)
    Phi, Gam = _zoh(A, B, Ts)
    # state [x, I]; e_k = -c x_k (r = 0); I_{k} = I_{k-1} + Ki Ts e_k; u_k = Kp e_k + I_k
    L = np.zeros((3, 3))
    L[:2, :2] = Phi - np.outer(Gam, (Kp + Ki * Ts) * c)
    L[:2, 2] = Gam
    L[2, :2] = -Ki * Ts * c
    L[2, 2] = 1.0
    return float(max(abs(np.linalg.eigvals(L))))


def stability_limit(
    radius: Callable[[float], float], lo: float = 1e-7, hi: float = 1e-2, iters: int = 60
) -> float | None:
    """Largest `Ts` in `[lo, hi]` with `radius(Ts) < 1` (bisection from a stable `lo`); None if `lo` is unstable."""
    if radius(lo) >= 1.0:
        return None
    if radius(hi) < 1.0:
        return hi
    a, b = math.log(lo), math.log(hi)
    for _ in range(iters):
        m = 0.5 * (a + b)
        a, b = (m, b) if radius(math.exp(m)) < 1.0 else (a, m)
    return math.exp(a)


def period_config(cfg: TsAnalysisConfig, Ts: float) -> TsAnalysisConfig:
    """The configuration of one grid period: the plant sampled at `Ts` for `excitation_s` seconds, refused
    (naming the period) when its plant or its data could not be built."""
    samples = max(MIN_SAMPLES, cfg.excitation_s / Ts)  # a float: checked before it is made an index
    what = f"ts_grid: excitation_s = {cfg.excitation_s:g} s at Ts = {Ts:g} s is {samples:.3g} samples"
    check_data_size(samples, model_lags(cfg.offline.model), what, "Shorten excitation_s or drop the shortest periods")
    n = round(samples)
    offline = dataclasses.replace(cfg.offline, excitation=dataclasses.replace(cfg.offline.excitation, n_samples=n))
    c = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, Ts=Ts), offline=offline)
    try:
        build.plant(c.plant, Ts, c.seed)
    except ConfigError as exc:
        raise ConfigError(f"ts_grid: the period {Ts:g} s: {exc}") from exc
    return c


def ts_study(cfg: TsAnalysisConfig, out_dir: Path) -> dict[str, Any]:
    """Identify the model at every `Ts` of `cfg.ts_grid`; write `ts_analysis.json` and `fig1_ts.png`."""
    validate(cfg)
    cfg = normalize(cfg)
    if cfg.offline.data.path:
        raise ConfigError("ts-analysis identifies the simulated plant at every Ts of ts_grid; a measured record has "
                          "one period (leave offline.data.path null)")  # fmt: skip
    grid = cfg.ts_grid
    if not grid or not all(isinstance(v, float | int) and math.isfinite(v) and v > 0 for v in grid):
        raise ConfigError(f"ts_grid must be a non-empty list of periods > 0 [s] (got {list(grid)})")
    twice = sorted({v for v in grid if list(grid).count(v) > 1})
    if twice:
        raise ConfigError(f"ts_grid names {twice[0]:g} s more than once; give each period once (got {list(grid)})")
    if not (cfg.excitation_s > 0 and cfg.ubsp_factor > 1):
        raise ConfigError(f"excitation_s must be > 0 and ubsp_factor > 1 (got {cfg.excitation_s}, {cfg.ubsp_factor})")
    configs = {Ts: period_config(cfg, Ts) for Ts in sorted(grid)}  # every period checked before any is studied
    artifacts.check_writable(out_dir)
    rows = []
    for Ts, c in configs.items():
        n = c.offline.excitation.n_samples
        row: dict[str, Any] = {"Ts": Ts, "n_samples": n}
        try:
            plant, reference, settings = objects(c)
            settings = identification_only(settings)
            d = undelayed(identification_data(plant, reference, settings, np.random.default_rng(c.seed)), plant,
                          settings)  # fmt: skip
            with thread_limits(settings.threads):
                model_rlo = build.rlo_settings(settings.model.rlo, c.seed, "offline.model.rlo")
                fit = kind_of(settings.model.kind).fit(settings, d, model_rlo)
                d = fit.data
                m = test_metrics(fit.model, d)
            row |= {k: v for k, v in m.items() if not k.startswith("_")}
            row["mean_abs_emod_test"] = m["sum_abs_emod_test"] / d.k[d.parts["test"]].size
        except Exception as exc:  # a period at which identification fails is a result too
            row["error"] = " ".join(str(exc).split()) or type(exc).__name__  # one line, whatever it said
            log.warning("Ts = %g: %s", Ts, row["error"])
        log.info("Ts = %g: sum|e_mod| = %s", Ts, row.get("sum_abs_emod_test"))
        rows.append(row)
    ok = [r for r in rows if "mean_abs_emod_test" in r and np.isfinite(r["mean_abs_emod_test"])]
    if not ok:
        raise ConfigError(f"ts-analysis: identification failed at every period of ts_grid ({rows[0].get('error')})")
    ts = np.array([r["Ts"] for r in ok])
    err = np.array([r["mean_abs_emod_test"] for r in ok])
    out: dict[str, Any] = {"grid": rows, "ubsp_factor": cfg.ubsp_factor}
    if len(ok) >= 4:
        i, fits = corner(ts, err)
        out["csp"] = float(ts[i])
        out["ubsp"] = float(ts[err <= cfg.ubsp_factor * err[i]].max())
        out["fits"] = fits
    buck = BuckConverter(uncertainty=False, delay=False)
    out["stability_limit"] = {
        "case1": stability_limit(lambda T: case1_radius(buck, T)),
        "pi": stability_limit(lambda T: pi_radius(buck, T)),
    }
    periods = np.logspace(-6, -2.5, 80)
    kp, ki = PI_GAINS
    radii = {"Case 1, eq. (38)": (periods, np.array([case1_radius(buck, T) for T in periods])),
             f"PI (Kp {kp:g}, Ki {ki:g})": (periods, np.array([pi_radius(buck, T, kp, ki) for T in periods])),
             }  # fmt: skip
    fig = plots.ts_figure(out, radii)
    fig.savefig(out_dir / "fig1_ts.png", dpi=120)
    plots.close(fig)
    artifacts.write_json(out_dir / "ts_analysis.json", out)
    return out
