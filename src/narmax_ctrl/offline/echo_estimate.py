"""`model.echo: estimate`: the output's delayed self-term `zeta y(t - tau(t))` of eq. (1b) from the record alone.

Nothing comes from the plant: only the input, the output and the sampling period. The search's regression
(`y_k` on its echo `y(t_k - tau(t_k))`, the input and output lags and the lags' echoes) is linear in its
coefficients for a given schedule, so the schedule is searched on the residual with the coefficients solved
for each (variable projection); the found schedule's gain is then `echo.estimate_zeta`'s:

1. a scan of fixed delays, and periodic schedules `tau(t) = tau0 + tau1 sin(omega t + phi)` (mean, relative
   amplitude, frequency, phase) through a delay track: the best fixed delay of each short window
   (`delay_track`), the laws through it found by consensus (`law_starts`). The residual's minimum in the
   schedule is a fraction of a ringing period wide (on the buck converter one sample off in `tau0`, or
   0.01 rad/s in `omega`, triples it), too narrow for a grid of the four parameters to land in;
2. those laws moved by Nelder-Mead, the best of them again on every training sample with a
   finer simplex (the echo's coefficient needs the delay to a fraction of a sample: one sample off
   halves it), then it and the best fixed delay refined by nonlinear least squares
   (`scipy.optimize.least_squares`), all on the lags of step 3;
3. kept where the validation part's one-step residual or its free run (30) falls by `min_gain` against the
   least-squares ARX without an echo, both on the lags `1..check_order` (a short fixed delay is then an
   output lag, not an echo); otherwise "no echo found". The free run tells an echo that the output lags
   absorb step by step (a slow law, a small gain) from none: the black-box run drifts where the echo's run
   does not. The periodic law is kept over the fixed delay only where it lowers that
   residual by `min_gain_periodic` more.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares, minimize

from ..config import EchoEstimateCfg
from ..echo import DelaySchedule, Echo, estimate_zeta

log = logging.getLogger(__name__)

#: `free_run_nrmse`: a run farther than this many spreads of the output from its mean has diverged
DIVERGED = 10.0


@dataclass(frozen=True)
class Lagged:
    """The record and a regression's lags."""

    u: np.ndarray
    y: np.ndarray
    t: np.ndarray
    Ts: float
    u_lags: tuple[int, ...]
    y_lags: tuple[int, ...]

    def design(self, rows: np.ndarray, echo: np.ndarray | None) -> np.ndarray:
        """The regressors of `y[rows]`: with `echo` (`y(t_k - tau(t_k))` of every sample) its own echo first
        and the output lags' echoes; then the input and output lags and a constant."""
        cols = [self.u[rows - i] for i in self.u_lags] + [self.y[rows - j] for j in self.y_lags]
        if echo is not None:
            cols = [echo[rows], *cols, *(echo[rows - j] for j in self.y_lags)]
        return np.stack([*cols, np.ones(rows.size)], -1)

    def echo_at(self, i: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """`y(t_i - tau)` (`tau` in samples, at least one: a shorter echo would hold `y_i` itself, the target of
        the regression), interpolated linearly; the output before the record: its first."""
        a = np.maximum(tau, 1.0)
        j = np.floor(a).astype(np.int64)
        f = a - j
        return (1.0 - f) * self.y[np.clip(i - j, 0, None)] + f * self.y[np.clip(i - j - 1, 0, None)]

    def echo_of(self, schedule: DelaySchedule) -> np.ndarray:
        """`y(t_k - tau(t_k))` of every sample."""
        return self.echo_at(np.arange(len(self.y)), schedule(self.t) / self.Ts)


def one_step_rms(rec: Lagged, fit: np.ndarray, rows: np.ndarray, schedule: DelaySchedule | None) -> float:
    """The one-step residual RMS on `rows` of the least squares fitted on `fit` (with the echo of `schedule`)."""
    echo = None if schedule is None else rec.echo_of(schedule)
    theta = np.linalg.lstsq(rec.design(fit, echo), rec.y[fit], rcond=None)[0]
    return float(np.sqrt(np.mean((rec.y[rows] - rec.design(rows, echo) @ theta) ** 2)))


def free_run_nrmse(rec: Lagged, fit: np.ndarray, check: np.ndarray, echo: Echo | None) -> float:
    """The free run (30) over the rows `check` (ascending, contiguous) of the least-squares ARX on `rec`'s lags
    fitted on `fit`, started from the measured samples: of `y` itself, or with `echo` of the undelayed output
    `w = y - zeta y(t - tau(t))`, the echo taken from the run's own outputs. Its RMS error over the output's
    spread on `check`; inf where the run leaves `DIVERGED` spreads of the record's mean or is not finite."""
    w = rec.y if echo is None else echo.remove(rec.y, rec.t)
    core = dataclasses.replace(rec, y=w)
    fit = fit[np.isfinite(core.design(fit, None)).all(1) & np.isfinite(w[fit])]
    theta = np.linalg.lstsq(core.design(fit, None), w[fit], rcond=None)[0]
    n_u, ul, yl = len(rec.u_lags), np.array(rec.u_lags), np.array(rec.y_lags)
    a_u, a_y, a_1 = theta[:n_u], theta[n_u:-1], theta[-1]
    y_run, w_run = rec.y.copy(), w.copy()
    mean, spread = float(rec.y.mean()), float(rec.y.std())
    if echo is not None:
        j, f = echo.taps(rec.t[check])
    for n, i in enumerate(check):
        w_run[i] = a_u @ rec.u[i - ul] + a_y @ w_run[i - yl] + a_1
        if echo is None:
            y_run[i] = w_run[i]
        elif j[n] == 0:  # the echo holds the predicted sample itself (`Echo.outputs`)
            y_run[i] = (w_run[i] + echo.zeta * f[n] * y_run[i - 1]) / (1.0 - echo.zeta * (1.0 - f[n]))
        else:
            y_run[i] = w_run[i] + echo.zeta * ((1.0 - f[n]) * y_run[i - j[n]] + f[n] * y_run[i - j[n] - 1])
        if not abs(y_run[i] - mean) <= DIVERGED * spread:  # also catches NaN
            return math.inf
    return float(np.sqrt(np.mean((rec.y[check] - y_run[check]) ** 2)) / spread)


class Projection:
    """The echo regression's residual on `rows` for a delay given at every sample its echoes reach from and
    its output lags: the echo columns projected off the lags' (computed once), then solved (variable
    projection). The samples `self.at` are those of the rows and their output lags, each once."""

    def __init__(self, rec: Lagged, rows: np.ndarray) -> None:
        self.rec, self.n = rec, rows.size
        self.Q = np.linalg.qr(rec.design(rows, None))[0]
        self.yp = rec.y[rows] - self.Q @ (self.Q.T @ rec.y[rows])
        lagged = np.stack([rows - j for j in (0, *rec.y_lags)], -1)  # (rows, 1 + output lags)
        self.at, self.columns = np.unique(lagged, return_inverse=True)  # the samples whose echo enters
        self.columns = self.columns.reshape(lagged.shape)
        self.t = rec.t[self.at]

    def residual(self, tau: np.ndarray) -> np.ndarray:
        """The residual for the delays `tau` [samples] of the samples `self.at`. The echo columns `C` projected
        off the lags are `P C = C - Q Q'C`; their normal equations `(P C)'(P C) = C'C - (Q'C)'(Q'C)` and
        `(P C)' yp = C' yp` (`yp` is projected already) need no projected copy of `C`."""
        C = self.rec.echo_at(self.at, tau)[self.columns]
        QC = self.Q.T @ C
        coef = np.linalg.lstsq(C.T @ C - QC.T @ QC, C.T @ self.yp, rcond=None)[0]
        return self.yp - C @ coef + self.Q @ (QC @ coef)

    def rss(self, tau: np.ndarray) -> float:
        r = self.residual(tau)
        return float(r @ r)

    def tau(self, p: np.ndarray) -> np.ndarray:
        """The delays [samples] of `p = [tau0 (samples), tau1 / tau0, omega, phi]` at `self.t`."""
        return p[0] * (1.0 + p[1] * np.sin(p[2] * self.t + p[3]))


def schedule_of(p: np.ndarray, Ts: float) -> DelaySchedule:
    """`p = [tau0 (samples), tau1 / tau0, omega, phi]` as a schedule in seconds."""
    tau0 = max(float(p[0]), 0.0) * Ts
    return DelaySchedule(tau0, float(np.clip(p[1], 0.0, 1.0)) * tau0, float(p[2]), float(p[3]))


def refine(proj: Projection, p0: np.ndarray, free: slice, upper: float, c: EchoEstimateCfg) -> np.ndarray:
    """The parameters `p0[free]` by nonlinear least squares on the projected residual (bounds: `tau0` in
    `[0, upper]` samples, `tau1 / tau0` in `[0, 1]`, `omega >= 0`)."""
    lo, hi = np.array([0.0, 0.0, 0.0, -np.inf])[free], np.array([upper, 1.0, np.inf, np.inf])[free]

    def res(x: np.ndarray) -> np.ndarray:
        p = p0.copy()
        p[free] = x
        return proj.residual(proj.tau(p))

    x = least_squares(res, np.clip(p0[free], lo, hi), bounds=(lo, hi), diff_step=c.diff_step,
                      max_nfev=c.max_nfev).x  # fmt: skip
    p = p0.copy()
    p[free] = x
    return p


def polish(proj: Projection, p0: np.ndarray, d_max: int, c: EchoEstimateCfg,
           step: list[float] | None = None) -> np.ndarray:  # fmt: skip
    """`p0` moved by Nelder-Mead, its first simplex `step` wide (default `c.simplex`: the residual's local
    minima, a ringing period apart in the delay, trap a gradient step), the parameters kept in their bounds;
    from the default simplex it stops at the coarser tolerances `c.coarse_xatol`, `c.coarse_ftol`."""
    lo, hi = np.array([0.0, 0.0, 0.0, -np.inf]), np.array([float(d_max), 1.0, np.inf, np.inf])

    def rss(x: np.ndarray) -> float:
        return proj.rss(proj.tau(np.clip(x, lo, hi)))

    simplex = np.vstack([p0, p0 + np.diag(c.simplex if step is None else step)])
    options: dict[str, Any] = {"initial_simplex": simplex, "maxfev": c.max_nfev}
    if step is None:  # a start only needs to be near its minimum: the best is polished again finely
        options |= {"xatol": c.coarse_xatol, "fatol": c.coarse_ftol * rss(p0)}
    x = minimize(rss, p0, method="Nelder-Mead", options=options).x
    return np.clip(x, lo, hi)


def fixed_scan(proj: Projection, d_min: int, d_max: int) -> np.ndarray:
    """Step 1a: the best fixed delay in `[d_min, d_max]` samples, as `[tau0, 0, 0, 0]`."""
    return min((np.array([d, 0.0, 0.0, 0.0]) for d in range(d_min, d_max + 1)),
               key=lambda p: proj.rss(np.full(proj.at.size, p[0])))  # fmt: skip


def delay_track(rec: Lagged, rows: np.ndarray, d_min: int, d_max: int,
                c: EchoEstimateCfg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Step 1b: in each window of `c.track_window` consecutive `rows`, the fixed delay in `[d_min, d_max]`
    samples at which the residual `r` of the regression without an echo correlates best with the output's
    own filtered part `v_k = y_k - sum_j a_j y_{k-j}` (that regression's output lags): by eq. (1b),
    `r_k ~ zeta v(t_k - tau(t_k))`. Returns the windows' mid times, their delays [samples] and the share of
    the window's residual the echo takes (`corr^2` times the window's `r^2`: the weight; a window of held
    levels says nothing about the delay)."""
    W = min(c.track_window, rows.size)
    rows = rows[: rows.size // W * W]
    X = rec.design(rows, None)
    theta = np.linalg.lstsq(X, rec.y[rows], rcond=None)[0]
    r = rec.y[rows] - X @ theta
    a = theta[len(rec.u_lags) : len(rec.u_lags) + len(rec.y_lags)]
    k = np.arange(rows[0] - d_max, rows[-1] + 1)  # the samples whose v enters
    v = rec.y[k] - sum(aj * rec.y[k - j] for aj, j in zip(a, rec.y_lags, strict=True))
    ds = np.arange(d_min, d_max + 1)
    nw = rows.size // W
    at = (rows - k[0]).reshape(nw, W)
    rv, vv = np.empty((nw, ds.size)), np.empty((nw, ds.size))
    for w in range(nw):  # window by window: `V` of every window at once is rows x delays, tens of megabytes
        V = v[at[w][:, None] - ds[None, :]]  # v at the window's samples less each delay
        rv[w], vv[w] = r[w * W : (w + 1) * W] @ V, np.einsum("ij,ij->j", V, V)
    fall = rv**2 / np.maximum(vv, np.finfo(float).tiny)
    best = np.argmax(fall, 1)
    return rec.t[rows].reshape(nw, W).mean(1), (d_min + best).astype(float), fall[np.arange(nw), best]


def law_starts(t: np.ndarray, d: np.ndarray, w: np.ndarray, span_s: float, c: EchoEstimateCfg) -> list[np.ndarray]:
    """Step 1c: periodic laws `tau0 + A sin(omega t) + B cos(omega t)` through the delay track (`delay_track`;
    many windows miss, locked on a neighbouring ringing period or on nothing): at `c.n_track_omega`
    frequencies from `min_cycles` to `max_cycles` periods over the training part, the law through
    `c.track_draws` random triples of windows (a fixed generator: the search is repeatable) whose windows
    within `c.track_f_scale` samples carry the most weight; the `c.n_refine` best refined by least squares on
    their windows (`c.track_rounds` times, the windows taken anew). As `[tau0 (samples), tau1 / tau0, omega, phi]`."""
    if d.size < 3 or not w.sum() > 0:  # too short a record for a law, or no window sees the delay
        return []
    rng = np.random.default_rng(0)
    omegas = np.linspace(c.min_cycles, c.max_cycles, c.n_track_omega) * 2 * math.pi / span_s
    draws = np.stack([rng.choice(d.size, 3, replace=False, p=w / w.sum()) for _ in range(c.track_draws)])
    found = []
    for om in omegas:
        M = np.stack([np.ones_like(t), np.sin(om * t), np.cos(om * t)], -1)
        x = _solve3(M[draws], d[draws])  # (draws, 3)
        inlier = np.abs(x @ M.T - d) < c.track_f_scale  # (draws, windows)
        score = inlier @ w
        i = int(np.argmax(score))
        found.append((float(score[i]), om, x[i]))
    found.sort(key=lambda f: -f[0])
    starts = []
    for _, om, x in found[: c.n_refine]:
        q = np.array([*x, om])
        for _ in range(c.track_rounds):  # least squares on the law's windows, they taken anew
            law = q[0] + q[1] * np.sin(q[3] * t) + q[2] * np.cos(q[3] * t)
            keep = np.abs(law - d) < c.track_f_scale
            tk, dk, sk = t[keep], d[keep], np.sqrt(w[keep])

            def res(p: np.ndarray, tk=tk, dk=dk, sk=sk) -> np.ndarray:
                return sk * (p[0] + p[1] * np.sin(p[3] * tk) + p[2] * np.cos(p[3] * tk) - dk)

            q = least_squares(res, q).x
        a0, A, B, om = q
        amp = math.hypot(A, B)
        starts.append(np.array([a0, min(amp / a0, 1.0) if a0 > 0 else 0.0, abs(om), math.atan2(B, A) * np.sign(om)]))
    return starts


def _solve3(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The laws through a stack of window triples: `A x = b` for each (3 x 3) `A`; the least-norm solution
    where one is singular (two windows a whole period of the law apart)."""
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return (np.linalg.pinv(A) @ b[..., None])[..., 0]


def free_run_gain(no_echo: float, with_echo: float) -> float:
    """How much lower the free run's error is with the echo (1: the run without it diverges and this one does
    not; -inf: this one diverges)."""
    if not math.isfinite(with_echo):
        return -math.inf
    return 1.0 - with_echo / no_echo if math.isfinite(no_echo) else 1.0


@dataclass
class EchoEstimate:
    """What `estimate` found: the echo (None: "no echo found") and its report for metrics.json."""

    echo: Echo | None
    report: dict[str, Any]


def estimate(u: np.ndarray, y: np.ndarray, t: np.ndarray, Ts: float, fit: np.ndarray, check: np.ndarray,
             u_lags: tuple[int, ...], y_lags: tuple[int, ...], c: EchoEstimateCfg) -> EchoEstimate:  # fmt: skip
    """The echo of the record `(u, y)` (times `t`, period `Ts`) fitted on the sample indices `fit` (ascending)
    and judged on `check`, the search on the lags `u_lags`, `y_lags` (`model.echo_u_lags`, `echo_y_lags`)."""
    t0 = time.perf_counter()
    u, y, t = (np.asarray(a, dtype=float) for a in (u, y, t))
    rec = Lagged(u, y, t, Ts, u_lags, y_lags)
    wide = Lagged(u, y, t, Ts, tuple(range(c.check_order + 1)), tuple(range(1, c.check_order + 1)))
    m = max(c.check_order, *u_lags, *y_lags)
    d_max = max(c.check_order + 2, int(c.max_delay_fraction * fit.size))
    fit = fit[fit - m - d_max - 1 >= 0]
    check = check[check - m >= 0]
    proj = Projection(rec, fit[:: c.stride])
    span_s = float(fit[-1] - fit[0]) * Ts
    best_fixed = fixed_scan(proj, c.check_order + 1, d_max)
    starts = law_starts(*delay_track(wide, fit, c.check_order + 1, d_max, c), span_s, c)
    near = Projection(wide, fit[:: c.polish_stride])  # the wider lags from here on
    polished = [polish(near, p, d_max, c) for p in starts]
    periodic = min(polished, key=lambda p: near.rss(near.tau(p))) if polished else best_fixed
    final = Projection(wide, fit)  # the last refinement on every training sample
    fixed = refine(final, best_fixed, slice(0, 1), d_max, c)
    periodic = refine(final, polish(final, periodic, d_max, c, c.fine_simplex), slice(None), d_max, c)
    base = one_step_rms(wide, fit, check, None)
    tried = []
    for p in (fixed, periodic):
        sched = schedule_of(p, Ts)
        tried.append((one_step_rms(wide, fit, check, sched), sched))
    (rms_f, s_f), (rms_p, s_p) = tried
    rms, sched = (rms_p, s_p) if rms_p < (1.0 - c.min_gain_periodic) * rms_f else (rms_f, s_f)
    gain = 1.0 - rms / base if base > 0 else 0.0
    echo = None
    try:
        echo = Echo(estimate_zeta(u, y, t, sched, Ts, u_lags, y_lags, fit), sched, Ts)
    except ValueError as exc:
        log.info("offline.model.echo=estimate: %s", exc)
    free = free_run_nrmse(wide, fit, check, None), free_run_nrmse(wide, fit, check, echo) if echo else math.inf
    free_gain = free_run_gain(*free)
    report: dict[str, Any] = {
        "found": False, "val_one_step_rms_no_echo": base, "val_one_step_rms_echo": rms, "improvement": gain,
        "val_free_run_nrmse_no_echo": _finite(free[0]), "val_free_run_nrmse_echo": _finite(free[1]),
        "free_run_improvement": _finite(free_gain),
        "min_gain": c.min_gain,
        "candidates": [{"law": law, **_sched_dict(s), "val_one_step_rms": r}
                       for law, (r, s) in zip(("fixed", "periodic"), tried, strict=True)],
    }  # fmt: skip
    if max(gain, free_gain) < c.min_gain or (echo is not None and abs(echo.zeta) < c.min_zeta):
        echo = None
    if echo is not None:
        report |= {"found": True, **_sched_dict(sched), "zeta": echo.zeta}
        log.info("offline.model.echo=estimate: echo found: zeta %.4f, tau(t) = %.4g + %.4g sin(%.4g t %+.3f) s; the "
                 "validation one-step residual %.1f %% and the free run %.1f %% below the ARX without it", echo.zeta,
                 sched.tau0, sched.tau1, sched.omega, sched.phi, 100 * gain, 100 * free_gain)  # fmt: skip
    else:
        log.info("offline.model.echo=estimate: no echo found (the best candidate lowers the validation one-step "
                 "residual by %.1f %% and the free run by %.1f %%, below offline.model.echo_estimate.min_gain = "
                 "%.0f %%); the model describes y", 100 * gain, 100 * free_gain, 100 * c.min_gain)  # fmt: skip
    report["estimate_s"] = time.perf_counter() - t0
    return EchoEstimate(echo, report)


def _finite(x: float) -> float | None:
    """`x`, or None (JSON's null) where it is not finite: a diverged run."""
    return x if math.isfinite(x) else None


def _sched_dict(s: DelaySchedule) -> dict[str, float]:
    return {"tau0": s.tau0, "tau1": s.tau1, "omega": s.omega, "phi": s.phi}
