"""Batched runs: many Case 3 configurations that share their structure, in one compiled loop.

Configurations that share the plant, the offline stage (so the seed and the
reference, which its hash covers), the input bounds and the structural
switches of Case 3 (which options are on) but differ in the numeric online
settings (`alpha`s, learning-rate caps, `K1`, the PI-type gains, the switch
thresholds) run as one batch: the exported C step
(`export_c.py`, its numeric settings set per instance) and the buck
converter transcribed to C (`BUCK_SOURCE`, the same arithmetic as
`plants/buck.py`) are driven by one C loop over the configurations. The
numbers equal those of one-by-one runs to rounding.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import export_c
from .closed_loop import TimeGrid, Trajectory
from .config import BuckCfg, Case3Cfg, ConfigError, RunOnlineConfig, resolve, validate
from .metrics import tracking_metrics
from .online.case3 import AdaptivePredictive
from .plants import BuckConverter


def _plant_source(p: BuckConverter) -> str:
    """The buck converter of `plants/buck.py` (exact hold step, delayed output) as C, parameters as constants."""
    q = p.p
    hist = p._hist  # the same history geometry
    c = {"L": q.L, "C": q.C, "R_NOM": q.R_nom, "R_L": q.R_L, "R_C": q.R_C, "R_M": q.R_M, "V_IN": q.V_in, "V_D": q.V_D,
         "DELTA_AMP": q.delta_amp if p.uncertainty else 0.0, "DELTA_PERIOD": q.delta_period, "ZETA": p.zeta,
         "TAU0": q.tau0, "TAU_OMEGA": q.tau_omega, "TS": p.Ts, "H": p.h, "X0_1": p.x0[0], "X0_2": p.x0[1],
         "LOAD_T": p.load_step[0] if p.load_step else math.inf, "LOAD_R": p.load_step[1] if p.load_step else 0.0,
         "VIN_T": p.vin_step[0] if p.vin_step else math.inf, "VIN_V": p.vin_step[1] if p.vin_step else 0.0}  # fmt: skip
    defs = "\n".join(f"#define BK_{k} ({'HUGE_VAL' if math.isinf(v) else repr(float(v))})" for k, v in c.items())
    defs += f"\n#define BK_PI ({math.pi!r})"
    ints = {"N_SUB": p.n_sub, "HIST": hist.size, "N_TERMS": hist.n_terms, "UNCERTAINTY": int(p.uncertainty),
            "HAS_VIN_STEP": int(p.vin_step is not None)}  # fmt: skip
    defs += "\n" + "\n".join(f"#define BK_{k} {v}" for k, v in ints.items())
    return BUCK_SOURCE.replace("/*DEFINES*/", defs)


class Batch:
    """A compiled batch of Case 3 loops on the buck converter (double precision)."""

    def __init__(self, ctrl: AdaptivePredictive, plant: BuckConverter, build_dir: Path) -> None:
        header, source = export_c.generate(ctrl, "double")
        plant_src = _plant_source(plant)
        key = hashlib.sha256((header + source + plant_src).encode()).hexdigest()[:16]
        folder = Path(build_dir) / f"batch_{key}"
        lib = folder / "libnarmax_batch.so"
        if not lib.is_file():
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "narmax_ctrl.h").write_text(header)
            (folder / "narmax_ctrl.c").write_text(source)
            (folder / "narmax_batch.c").write_text(plant_src)
            cc = export_c.compiler()
            if cc is None:
                raise RuntimeError("batched runs need a C compiler (gcc or cc) on PATH")
            srcs = [str(folder / "narmax_ctrl.c"), str(folder / "narmax_batch.c")]
            cmd = [cc, *export_c.CFLAGS, "-fPIC", "-shared", *srcs, "-o", str(lib), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise RuntimeError(f"C compilation failed:\n{res.stderr}")
        self.lib = ctypes.CDLL(str(lib))
        self.lib.narmax_ctrl_state_size.restype = ctypes.c_size_t
        self.state_size = int(self.lib.narmax_ctrl_state_size())
        self.lib.narmax_batch_run.restype = None
        dp = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        self.lib.narmax_batch_run.argtypes = [ctypes.c_int, ctypes.c_long, ctypes.c_void_p, dp, dp, dp, dp, dp,
                                              ctypes.c_double, ctypes.c_double]  # fmt: skip

    def run(self, settings: np.ndarray, r: np.ndarray, noise: np.ndarray, u_bounds: tuple[float, float]):
        """`settings` (B, NSET), `r` (B, N) targets, `noise` (B, N + 1) -> `(u, y)` each (B, N)."""
        B, N = r.shape
        states = ctypes.create_string_buffer(self.state_size * B)
        u, y = np.zeros((B, N)), np.zeros((B, N))
        self.lib.narmax_batch_run(B, N, ctypes.cast(states, ctypes.c_void_p), np.ascontiguousarray(settings),
                                  np.ascontiguousarray(r), np.ascontiguousarray(noise), u, y, *u_bounds)  # fmt: skip
        return u, y


def shareable(cfgs: list[RunOnlineConfig]) -> str | None:
    """Why these configurations cannot run as one batch, or None when they can."""
    from .experiment import offline_config
    from .offline import config_hash

    first = cfgs[0]

    def stage(c: RunOnlineConfig) -> str:
        return c.offline_dir or config_hash(offline_config(c, c.case.Ts or c.plant.Ts))

    for c in cfgs:
        if stage(c) != stage(first):
            return "the offline stage differs (its hash covers the plant, the scenario's reference and the seed)"
        if not isinstance(c.case, Case3Cfg) or not isinstance(c.plant, BuckCfg):
            return "batched runs are for case=case3 on plant=buck"
        structural = {f.name for f in dataclasses.fields(Case3Cfg)} - set(export_c.RUNTIME) - {"b0_band"}
        for name in structural:
            if getattr(c.case, name) != getattr(first.case, name):
                return f"case.{name} differs between the configurations (it is compiled in)"
        if dataclasses.replace(c.plant, noise_std=0.0) != dataclasses.replace(first.plant, noise_std=0.0):
            return "the plant differs between the configurations (only its noise may)"
        for key in ("excitation", "data", "model", "controller", "cache_dir", "seed"):
            if key != "seed" and getattr(c, key) != getattr(first, key):
                return f"{key} differs between the configurations"
        if (c.scenario.u_min, c.scenario.u_max, c.scenario.load_step, c.scenario.vin_step) != (
            first.scenario.u_min, first.scenario.u_max, first.scenario.load_step, first.scenario.vin_step):  # fmt: skip
            return "the scenario's bounds or plant changes differ between the configurations"
        if (c.report_dt, c.duration) != (first.report_dt, first.duration):
            return "report_dt and duration must be the same for the whole batch"
    return None


def run_batch(cfgs: list[RunOnlineConfig], build_dir: Path) -> tuple[list[dict[str, Any]], float]:
    """Run the configurations as one batch; their metrics (as run-online's) and the wall time of the loop."""
    from .experiment import make_case3, make_plant, make_reference

    cfgs = [resolve(c) for c in cfgs]
    for c in cfgs:
        validate(c)
    why = shareable(cfgs)
    if why:
        raise ConfigError(f"not one batch: {why}")
    c0 = cfgs[0]
    Ts = c0.case.Ts if c0.case.Ts is not None else c0.plant.Ts
    if abs(Ts - c0.report_dt) > 1e-12 * Ts:
        raise ConfigError("batched runs need the controller period equal to report_dt")
    grid = TimeGrid(Ts, c0.report_dt, c0.duration)
    N = grid.n_sim
    plant = make_plant(c0.plant, Ts, c0.seed, c0.scenario)
    ctrls = [make_case3(c, Ts, build_dir / "offline") for c in cfgs]
    batch = Batch(ctrls[0], plant, build_dir)
    t = (np.arange(N) + 1) * Ts
    refs = [make_reference(c.scenario.reference) for c in cfgs]
    r = np.stack([ref(t) for ref in refs])
    noise = np.zeros((len(cfgs), N + 1))
    for i, c in enumerate(cfgs):
        if c.plant.noise_std:
            noise[i] = c.plant.noise_std * np.random.default_rng(c.seed).standard_normal(N + 1)
    settings = np.array([export_c.runtime_values(k) for k in ctrls])
    u_bounds = (c0.scenario.u_min, c0.scenario.u_max)
    t0 = time.perf_counter()
    u, y = batch.run(settings, r, noise, u_bounds)
    wall = time.perf_counter() - t0
    out = []
    for i, c in enumerate(cfgs):
        traj = Trajectory(t=t, r=r[i], y=y[i], u=u[i], u_raw=u[i], x=np.zeros((N, 0)), signals=np.zeros((N, 0)),
                          state_names=(), signal_names=(), n_valid=N, steps_completed=N)  # fmt: skip
        bad = ~np.isfinite(y[i]) | (np.abs(y[i]) > c.y_bound)
        if bad.any():
            traj.n_valid = int(np.argmax(bad))
            traj.stop_reason = f"output beyond y_bound at step {traj.n_valid}"
            traj.diverged = True
        settle = c.settle_s if c.settle_s is not None else (refs[i].period or 0.0)
        m = tracking_metrics(traj, settle, *u_bounds)
        out.append({"case": c.case.name, "scenario": c.scenario.name, "Ts": Ts, "duration_s": c.duration,
                    "seed": c.seed, **m,
                    "diverged": traj.diverged, "backend": "c-batch"})  # fmt: skip
    return out, wall


BUCK_SOURCE = """/* The buck converter of plants/buck.py in C, and the batched closed loop. Generated by narmax-ctrl. */
#include <math.h>
#include "narmax_ctrl.h"
/*DEFINES*/

typedef struct {
    long k, i;
    double x1, x2, w;
    double hw[BK_HIST], hdl[BK_HIST], hdr[BK_HIST];
} buck_state;

static double load(double t) {
    double R = t < BK_LOAD_T ? BK_R_NOM : BK_LOAD_R;
    if (!BK_UNCERTAINTY) return R;
    return R + BK_DELTA_AMP * sin(2.0 * BK_PI * t / BK_DELTA_PERIOD);
}

static double tau(double t) { return BK_TAU0 * (1.0 + sin(BK_TAU_OMEGA * t)); }

static void expm2(double m11, double m12, double m21, double m22, double *e) {
    double s = 0.5 * (m11 + m22), n11 = m11 - s, q = n11 * n11 + m12 * m21, ch, sh, r;
    if (q < 0.0) { r = sqrt(-q); ch = cos(r); sh = sin(r) / r; }
    else if (q > 0.0) { r = sqrt(q); ch = cosh(r); sh = sinh(r) / r; }
    else { ch = 1.0; sh = 1.0; }
    double es = exp(s);
    e[0] = es * (ch + sh * n11); e[1] = es * sh * m12; e[2] = es * sh * m21; e[3] = es * (ch - sh * n11);
}

static double w_at(const buck_state *p, double s) {
    double q = s / BK_H;
    long i = (long)q;
    if (i >= p->i) i = p->i - 1;
    double th = q - i, th2 = th * th, th3 = th2 * th;
    long a = i % BK_HIST, b = (i + 1) % BK_HIST;
    return (2.0 * th3 - 3.0 * th2 + 1.0) * p->hw[a] + (th3 - 2.0 * th2 + th) * BK_H * p->hdr[a]
         + (3.0 * th2 - 2.0 * th3) * p->hw[b] + (th3 - th2) * BK_H * p->hdl[b];
}

static double output(const buck_state *p, double t, double w_t) {
    double v = w_t, s = t, c = 1.0;
    if (BK_N_TERMS == 0 || p->i == 0) return v;
    for (int j = 0; j < BK_N_TERMS; j++) {
        s -= tau(s);
        if (s < 0.0) break;
        c *= BK_ZETA;
        v += c * w_at(p, s);
    }
    return v;
}

static double buck_reset(buck_state *p) {
    p->k = 0; p->i = 0; p->x1 = BK_X0_1; p->x2 = BK_X0_2;
    double R = load(0.0), den = R + BK_R_C;
    p->w = (R * BK_R_C / den) * p->x1 + (R / den) * p->x2;
    p->hw[0] = p->w; p->hdl[0] = 0.0; p->hdr[0] = 0.0;
    return p->w;
}

static double buck_step(buck_state *p, double u) {
    double t_mid = (p->k + 0.5) * BK_TS, R = load(t_mid);
    double V_in = BK_HAS_VIN_STEP ? (t_mid < BK_VIN_T ? BK_V_IN : BK_VIN_V) : BK_V_IN;
    double den = R + BK_R_C;
    double a11 = -(BK_R_L + R * BK_R_C / den + BK_R_M * u) / BK_L, a12 = -R / (BK_L * den);
    double a21 = R / (BK_C * den), a22 = -1.0 / (BK_C * den);
    double b1 = ((V_in + BK_V_D) * u - BK_V_D) / BK_L, det = a11 * a22 - a12 * a21;
    double xs1 = -a22 * b1 / det, xs2 = a21 * b1 / det, e[4];
    expm2(a11 * BK_H, a12 * BK_H, a21 * BK_H, a22 * BK_H, e);
    double c1 = R * BK_R_C / den, c2 = R / den, g1 = c1 * a11 + c2 * a21, g2 = c1 * a12 + c2 * a22;
    double d1 = p->x1 - xs1, d2 = p->x2 - xs2, w = p->w;
    p->hdr[p->i % BK_HIST] = g1 * d1 + g2 * d2;
    for (int n = 0; n < BK_N_SUB; n++) {
        double n1 = e[0] * d1 + e[1] * d2, n2 = e[2] * d1 + e[3] * d2;
        d1 = n1; d2 = n2;
        w = c1 * (xs1 + d1) + c2 * (xs2 + d2);
        p->i++;
        long j = p->i % BK_HIST;
        p->hw[j] = w; p->hdl[j] = p->hdr[j] = g1 * d1 + g2 * d2;
    }
    p->x1 = xs1 + d1; p->x2 = xs2 + d2; p->w = w;
    p->k++;
    return BK_ZETA != 0.0 ? output(p, p->k * BK_TS, w) : w;
}

void narmax_batch_run(int B, long N, void *ctrl_states, const double *set, const double *r, const double *noise,
                      double *u_out, double *y_out, double u_lo, double u_hi) {
    static buck_state plant;
    narmax_ctrl_state *ctrls = (narmax_ctrl_state *)ctrl_states;
    for (int b = 0; b < B; b++) {
        narmax_ctrl_state *s = &ctrls[b];
        narmax_ctrl_init(s);
        for (int i = 0; i < NC_NSET; i++) narmax_ctrl_set(s, i, set[b * NC_NSET + i]);
        double y = buck_reset(&plant) + noise[b * (N + 1)];
        for (long k = 0; k < N; k++) {
            double u = narmax_ctrl_step(s, r[b * N + k], y);
            u = u < u_lo ? u_lo : (u > u_hi ? u_hi : u);
            y = buck_step(&plant, u) + noise[b * (N + 1) + k + 1];
            u_out[b * N + k] = u;
            y_out[b * N + k] = y;
        }
    }
}
"""


def expand(overrides: list[str]) -> list[list[str]]:
    """Hydra-style sweep overrides (`key=a,b`) into the list of every combination."""
    import itertools

    axes = []
    for o in overrides:
        key, _, values = o.partition("=")
        split = values.split(",") if not values.startswith("[") else [values]
        axes.append([f"{key}={v}" for v in split])
    return [list(combo) for combo in itertools.product(*axes)] if axes else [[]]


def main(argv: list[str] | None = None) -> int:
    """`run-batch key=a,b key2=c,d ...`: the grid of configurations as one compiled batch (Case 3, buck)."""
    import argparse
    import logging
    import sys
    from datetime import datetime

    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    from . import artifacts, report
    from . import cli as _cli  # noqa: F401  (importing it registers the schemas)

    ap = argparse.ArgumentParser(prog="run-batch", description=main.__doc__)
    ap.add_argument("overrides", nargs="*", help="run-online overrides; comma lists are swept (key=a,b)")
    ap.add_argument("--out", type=Path, default=None, help="results folder (default outputs/batch/<time>)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    log = logging.getLogger("narmax_ctrl.batch")
    out = args.out or Path("outputs") / "batch" / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    combos = expand(args.overrides)
    try:
        with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
            cfgs = [OmegaConf.to_object(compose("run_online", overrides=c)) for c in combos]
        artifacts.check_writable(out)
        results, wall = run_batch(cfgs, Path(cfgs[0].cache_dir) / "c")
    except (ConfigError, PermissionError, RuntimeError) as exc:
        log.error("run-batch: %s", str(exc).splitlines()[0])
        return 2
    except Exception as exc:  # a composition error: Hydra's message is the clear part
        log.error("run-batch: %s", str(exc).splitlines()[0])
        return 2
    rows = []
    for i, (combo, m) in enumerate(zip(combos, results, strict=True)):
        artifacts.write_json(out / str(i) / "metrics.json", m | {"overrides": combo})
        rows.append({"rank": 0, "run": ", ".join(combo) or "default", **{k: m.get(k) for k in report.COLUMNS[2:]}})
    rows.sort(key=lambda r: (r["sum_abs_e"] is None, r["sum_abs_e"] or 0.0))
    for i, r in enumerate(rows, 1):
        r["rank"] = i
    (out / "batch.md").write_text(report.markdown(rows))
    simulated = sum(m["duration_s"] for m in results)
    log.info("%d configurations, %g s simulated in %.3g s: %.3g x real time; table in %s", len(results), simulated,
             wall, simulated / wall, (out / "batch.md").resolve())  # fmt: skip
    sys.stdout.write(report.markdown(rows))
    return 0
