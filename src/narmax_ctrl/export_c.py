"""Export the adaptive Case 3 controller as a self-contained C99 library for a microcontroller.

`generate(ctrl)` writes `narmax_ctrl.h` / `narmax_ctrl.c` from an
`AdaptivePredictive` controller: the offline weights as constant
initialisers, the online settings as constants, all state in one struct (no
dynamic memory, nothing from libc beyond `math.h`). The C step is a line-by-
line transcription of `online/case3.py` (same order of operations), so in
`double` it reproduces the Python loop to rounding; `float` halves the memory.

    narmax_ctrl_state s;
    narmax_ctrl_init(&s);
    every period:  u_k = narmax_ctrl_step(&s, r_k, y_km1);   (r_k: target of the next sample)
"""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .config import ExportConfig
from .controllers.base import Controller, Observation
from .online.case3 import SIGNALS, AdaptivePredictive

CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"]

#: the numeric online settings kept in the state (changeable per instance with `narmax_ctrl_set`), in order
RUNTIME = ("alpha_P", "alpha_C", "alpha_X", "eta_bar_P", "eta_bar_C", "eta_bar_X", "eps", "K1", "Kp_X", "Ki_X",
           "switch_k", "switch_back_steps", "b0_lo", "b0_hi", "rmse", "b0_offline", "leak", "trust_radius",
           "learn_band", "dead_zone", "noise_tau")  # fmt: skip


def runtime_values(ctrl: AdaptivePredictive) -> list[float]:
    """The values of `RUNTIME` for a controller."""
    s = ctrl.s
    named = {"b0_lo": s.b0_band[0], "b0_hi": s.b0_band[1], "rmse": ctrl.rmse, "b0_offline": ctrl.b0_offline}
    return [float(named[k]) if k in named else float(getattr(s, k)) for k in RUNTIME]


def _array(values: np.ndarray, fmt: str, suffix: str) -> str:
    items = [format(float(v), fmt) + suffix for v in np.ravel(values)]
    lines = [", ".join(items[i : i + 4]) for i in range(0, len(items), 4)]
    return "{\n    " + ",\n    ".join(lines) + "\n}"


def generate(ctrl: AdaptivePredictive, dtype: str = "double") -> tuple[str, str]:
    """`(header, source)` of the C library for `ctrl` at its initial (offline) weights."""
    if dtype not in ("double", "float"):
        raise ValueError(f"dtype must be 'double' or 'float' (got {dtype!r})")
    s, P, C = ctrl.s, ctrl.model0, ctrl.ctrl0
    from .online.jacobians import FuzzyJacobian, NarxJacobian

    Pj, Cj = NarxJacobian(P), FuzzyJacobian(C)
    nu, ny = len(P.u_lags), len(P.y_lags)
    L = max(max(C.q, max(P.u_lags)), max(P.y_lags), C.p)
    lit = "{:.17g}" if dtype == "double" else "{:.9e}f"
    fmt = ".17g" if dtype == "double" else ".9e"

    def c(v: float) -> str:
        return lit.format(float(v))

    consts = {
        "NH": P.hidden.out_features, "NIN": nu + ny, "NU": nu, "NY": ny, "NP": Pj.theta.size,
        "NR": C.n, "NM": C.M, "DIM": C.dim, "CP": C.p, "CQ": C.q, "NC": Cj.theta.size, "L": L,
        "IU0": P.u_lags.index(0),
    }  # fmt: skip
    flags = {
        "ADAPT_MODEL": s.adapt_model, "ADAPT_CONTROLLER": s.adapt_controller, "PREDICTIVE_PI": s.predictive == "pi",
        "SWITCH_S": s.switch_s, "ERROR_PLANT": s.controller_error == "plant", "HIST_APPLIED": s.ctrl_hist == "applied",
        "JAC_DIFFERENCE": s.plant_jacobian == "difference", "THEOREM4": s.theorem4, "MODEL_SWITCH": s.model_switch,
        "B0_GUARD": s.b0_guard, "ADAPT": s.adapt, "TEACH_INTEGRAL": s.teach == "integral",
    }  # fmt: skip
    reals = {"TS": ctrl.Ts, "S_U": P.S_u, "S_Y": P.S_y, "U_LO": ctrl.u_lo, "U_HI": ctrl.u_hi,
             "FLOOR": C.width_floor, "C_SU": C.S_u, "C_SY": C.S_y}  # fmt: skip
    macro = {"alpha_P": "ALPHA_P", "alpha_C": "ALPHA_C", "alpha_X": "ALPHA_X", "eta_bar_P": "ETA_BAR_P",
             "eta_bar_C": "ETA_BAR_C", "eta_bar_X": "ETA_BAR_X", "eps": "EPS", "K1": "K1", "Kp_X": "KP_X",
             "Ki_X": "KI_X", "switch_k": "SWITCH_K", "switch_back_steps": "SWITCH_BACK", "b0_lo": "B0_LO",
             "b0_hi": "B0_HI", "rmse": "RMSE", "b0_offline": "B0_OFF", "leak": "LEAK", "trust_radius": "TRUST",
             "learn_band": "LEARN_BAND", "dead_zone": "DEAD_ZONE", "noise_tau": "NOISE_TAU"}  # fmt: skip
    defines = "\n".join(
        [f"#define NC_{k} {v}" for k, v in consts.items()]
        + [f"#define NC_{k} {int(v)}" for k, v in flags.items()]
        + [f"#define NC_{k} ((real){c(v)})" for k, v in reals.items()]
        + [f"#define NC_NSET {len(RUNTIME)}"]
        + [
            f"#define NC_{macro[k]} (s->set[{i}])  /* {k}: runtime, narmax_ctrl_set(s, {i}, v) */"
            for i, k in enumerate(RUNTIME)
        ]
    )
    header = HEADER.format(real=dtype, defines=defines, nsig=len(SIGNALS))
    source = SOURCE.format(
        real=dtype,
        ulags=", ".join(str(i) for i in P.u_lags),
        ylags=", ".join(str(j) for j in P.y_lags),
        theta_p=_array(Pj.theta, fmt, "f" if dtype == "float" else ""),
        theta_c=_array(Cj.theta, fmt, "f" if dtype == "float" else ""),
        nsig_lit=len(SIGNALS),
        set0=_array(np.array(runtime_values(ctrl)), fmt, "f" if dtype == "float" else ""),
        fabs="fabsf" if dtype == "float" else "fabs",
        tanh="tanhf" if dtype == "float" else "tanh",
        exp="expf" if dtype == "float" else "exp",
        log1p="log1pf" if dtype == "float" else "log1p",
        sqrt="sqrtf" if dtype == "float" else "sqrt",
    )
    return header, source


def write(ctrl: AdaptivePredictive, out_dir: Path, dtype: str = "double") -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    header, source = generate(ctrl, dtype)
    h, c = out_dir / "narmax_ctrl.h", out_dir / "narmax_ctrl.c"
    h.write_text(header)
    c.write_text(source)
    return h, c


def export(cfg: ExportConfig, out_dir: Path) -> dict:
    """`export-c` without Hydra: the Case 3 controller of `cfg` (offline stage from the cache) as C files."""
    from . import artifacts
    from .config import ConfigError, validate
    from .experiment import make_case3

    validate(cfg)
    if cfg.case.name != "case3":
        raise ConfigError("export-c exports Case 3 (case=case3)")
    if cfg.export.dtype not in ("double", "float"):
        raise ConfigError(f"export.dtype must be 'double' or 'float' (got {cfg.export.dtype!r})")
    artifacts.check_writable(out_dir)
    Ts = cfg.case.Ts if cfg.case.Ts is not None else cfg.plant.Ts
    ctrl = make_case3(cfg, Ts, out_dir)
    h, c = write(ctrl, out_dir, cfg.export.dtype)
    size = 8 if cfg.export.dtype == "double" else 4
    report = {"header": str(h), "source": str(c), "dtype": cfg.export.dtype, "compiler": compiler(),
              "constant_bytes": (ctrl.P.theta.size + ctrl.C.theta.size) * size, "state_bytes": None}  # fmt: skip
    if report["compiler"]:
        with tempfile.TemporaryDirectory() as tmp:
            shutil.copy(h, tmp)
            shutil.copy(c, tmp)
            lib = ctypes.CDLL(str(compile_shared(Path(tmp))))
            lib.narmax_ctrl_state_size.restype = ctypes.c_size_t
            report["state_bytes"] = int(lib.narmax_ctrl_state_size())
    artifacts.write_json(out_dir / "export.json", report)
    return report


def compiler() -> str | None:
    """The system C compiler, if any."""
    return shutil.which("gcc") or shutil.which("cc")


def compile_shared(folder: Path, extra: list[str] | None = None) -> Path:
    """Build `narmax_ctrl.c` in `folder` into a shared library (warnings are errors)."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (gcc or cc) found on PATH")
    lib = folder / "libnarmax_ctrl.so"
    cmd = [cc, *CFLAGS, "-fPIC", "-shared", *(extra or []), str(folder / "narmax_ctrl.c"), "-o", str(lib), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"C compilation failed:\n{res.stderr}")
    return lib


class CStep(Controller):
    """The compiled Case 3 step behind the `Controller` interface (`online.backend=c`)."""

    signal_names = SIGNALS

    def __init__(self, ctrl: AdaptivePredictive, dtype: str = "double", build_dir: Path | None = None) -> None:
        super().__init__(ctrl.Ts)
        header, source = generate(ctrl, dtype)
        key = hashlib.sha256((header + source).encode()).hexdigest()[:16]
        self._dir = Path(build_dir or tempfile.mkdtemp(prefix="narmax_ctrl_c_")) / key
        if not (self._dir / "libnarmax_ctrl.so").is_file():
            self._dir.mkdir(parents=True, exist_ok=True)
            (self._dir / "narmax_ctrl.h").write_text(header)
            (self._dir / "narmax_ctrl.c").write_text(source)
            compile_shared(self._dir)
        self.lib = ctypes.CDLL(str(self._dir / "libnarmax_ctrl.so"))
        real = ctypes.c_double if dtype == "double" else ctypes.c_float
        self.lib.narmax_ctrl_state_size.restype = ctypes.c_size_t
        self.lib.narmax_ctrl_step.restype = real
        self.lib.narmax_ctrl_step.argtypes = [ctypes.c_void_p, real, real]
        self.lib.narmax_ctrl_signals.restype = ctypes.POINTER(real)
        self.lib.narmax_ctrl_signals.argtypes = [ctypes.c_void_p]
        self.state = ctypes.create_string_buffer(self.lib.narmax_ctrl_state_size())
        self._step = self.lib.narmax_ctrl_step
        self._ptr = ctypes.cast(self.state, ctypes.c_void_p)
        self.reset()

    @property
    def state_bytes(self) -> int:
        return ctypes.sizeof(self.state)

    def reset(self) -> None:
        self.lib.narmax_ctrl_init(self._ptr)
        self._sig = np.ctypeslib.as_array(self.lib.narmax_ctrl_signals(self._ptr), shape=(len(SIGNALS),))

    def step(self, obs: Observation) -> float:
        return self._step(self._ptr, obs.r, obs.y_prev)

    def signals(self) -> np.ndarray:
        return self._sig.astype(float)


HEADER = """/* narmax_ctrl: the adaptive Case 3 controller (two-stage neural-fuzzy predictive control), exported by
 * narmax-ctrl. C99, no dynamic memory, nothing from libc beyond math.h.
 *
 *   narmax_ctrl_state s;            all state: put it in static memory
 *   narmax_ctrl_init(&s);           once, before the first period
 *   u = narmax_ctrl_step(&s, r, y); every period Ts: r = target of the next output sample,
 *                                   y = the output measured now; returns the input to hold until the next call
 */
#ifndef NARMAX_CTRL_H
#define NARMAX_CTRL_H
#include <stddef.h>

typedef {real} real;

{defines}

typedef struct {{
    real theta_p[NC_NP];                 /* plant model weights (adapted online) */
    real theta_c[NC_NC];                 /* fuzzy controller weights (adapted online) */
    real inv_sig[NC_NR * NC_NM], sigmoid[NC_NR * NC_NM];
    real hist[NC_L + 1][5];              /* lag i: applied u, u_F, measured y, predicted y, reference */
    real sens[NC_L + 1][NC_NP + 3 * NC_NC];  /* d yhat/dW_P, d u/dW_C, d u_F/dW_C, d yhat/dW_C per lag */
    real x_prev[NC_NIN], d_prev[NC_DIM];
    real secant, integral_x, sx_prev;
    int started, secant_valid, switched, good_steps;
    long counts[12];                     /* steps, model updates, post fails P, controller updates, post fails C,
                                            b0 rejected, switches, s on, s toggles, saturated, paused,
                                            trust-region projections */
    real noise_ms, e_last, e_f;          /* the noise estimate and the low-passed error */
    int s_prev;
    real sig[{nsig}];                       /* the signals of the last step, as in the Python loop */
    real set[NC_NSET];                   /* the numeric online settings (see the defines above) */
}} narmax_ctrl_state;

void narmax_ctrl_init(narmax_ctrl_state *s);
real narmax_ctrl_step(narmax_ctrl_state *s, real r_k, real y_km1);
size_t narmax_ctrl_state_size(void);
real *narmax_ctrl_signals(narmax_ctrl_state *s);
void narmax_ctrl_set(narmax_ctrl_state *s, int index, real value);  /* after init, before the first step */

#endif
"""

SOURCE = """/* narmax_ctrl.c: generated by narmax-ctrl's export-c; a transcription of online/case3.py. */
#include <math.h>
#include "narmax_ctrl.h"

static const int U_LAGS[NC_NU] = {{{ulags}}};
static const int Y_LAGS[NC_NY] = {{{ylags}}};
static const real THETA_P0[NC_NP] = {theta_p};
static const real THETA_C0[NC_NC] = {theta_c};
static const real SET0[NC_NSET] = {set0};
/* -- state layout helpers */
#define W1(t, j, i) ((t)[(j) * NC_NIN + (i)])
#define B1(t, j) ((t)[NC_NH * NC_NIN + (j)])
#define W2(t, j) ((t)[NC_NH * NC_NIN + NC_NH + (j)])
#define B2(t) ((t)[NC_NH * NC_NIN + 2 * NC_NH])
#define CC(t, i, j) ((t)[(i) * NC_DIM + (j)])
#define CEN(t, i, m) ((t)[NC_NR * NC_DIM + (i) * NC_NM + (m)])
#define WRAW(t, i, m) ((t)[NC_NR * NC_DIM + NC_NR * NC_NM + (i) * NC_NM + (m)])
#define HH(t, m) ((t)[NC_NR * NC_DIM + 2 * NC_NR * NC_NM + (m)])
#define GP(s, r) ((s)->sens[r])
#define HU(s, r) ((s)->sens[r] + NC_NP)
#define HF(s, r) ((s)->sens[r] + NC_NP + NC_NC)
#define HY(s, r) ((s)->sens[r] + NC_NP + 2 * NC_NC)
enum {{ U = 0, UF = 1, Y = 2, YH = 3, R = 4 }};

static real sat(real u) {{ return u < NC_U_LO ? NC_U_LO : (u > NC_U_HI ? NC_U_HI : u); }}
static real rmin(real a, real b) {{ return a < b ? a : b; }}

static real narx_forward(const real *t, const real *x, real *hd) {{
    real acc = B2(t);
    for (int j = 0; j < NC_NH; j++) {{
        real a = B1(t, j);
        for (int i = 0; i < NC_NIN; i++) a += W1(t, j, i) * x[i];
        hd[j] = {tanh}(a);
        acc += W2(t, j) * hd[j];
    }}
    return acc / NC_S_Y;
}}

static real narx_grads(const real *t, const real *x, real *gx, real *gth) {{
    real hd[NC_NH];
    real y = narx_forward(t, x, hd), inv = (real)1 / NC_S_Y;
    for (int i = 0; i < NC_NIN; i++) gx[i] = 0;
    for (int j = 0; j < NC_NH; j++) {{
        real delta = W2(t, j) * ((real)1 - hd[j] * hd[j]) * inv;
        for (int i = 0; i < NC_NIN; i++) {{
            gth[j * NC_NIN + i] = delta * x[i];
            gx[i] += delta * W1(t, j, i);
        }}
        gth[NC_NH * NC_NIN + j] = delta;
        gth[NC_NH * NC_NIN + NC_NH + j] = hd[j] * inv;
    }}
    gth[NC_NH * NC_NIN + 2 * NC_NH] = inv;
    return y;
}}

static real narx_value_gain(const real *t, const real *x, int col, real *gain) {{
    real hd[NC_NH];
    real y = narx_forward(t, x, hd), g = 0;
    for (int j = 0; j < NC_NH; j++) g += W2(t, j) * ((real)1 - hd[j] * hd[j]) * W1(t, j, col);
    *gain = g / NC_S_Y;
    return y;
}}

static void fuzzy_refresh(narmax_ctrl_state *s) {{
    for (int i = 0; i < NC_NR; i++)
        for (int m = 0; m < NC_NM; m++) {{
            real r = WRAW(s->theta_c, i, m);
            real sp = r > 0 ? r + {log1p}({exp}(-r)) : {log1p}({exp}(r));
            s->inv_sig[i * NC_NM + m] = (real)1 / (NC_FLOOR + sp);
            s->sigmoid[i * NC_NM + m] = (real)1 / ((real)1 + {exp}(-r));
        }}
}}

static void fuzzy_project(narmax_ctrl_state *s) {{
    for (int m = 0; m < NC_NM; m++) {{
        real lo = NC_U_LO * NC_C_SU, hi = NC_U_HI * NC_C_SU, h = HH(s->theta_c, m);
        HH(s->theta_c, m) = h < lo ? lo : (h > hi ? hi : h);
    }}
    fuzzy_refresh(s);
}}

static void fuzzy_firing(const narmax_ctrl_state *s, const real *d, real diff[NC_NR][NC_NM], real *phi) {{
    real z[NC_NR], smin = (real)1e30, tot = 0;
    for (int i = 0; i < NC_NR; i++) {{
        real a = 0;
        for (int j = 0; j < NC_DIM; j++) a += CC(s->theta_c, i, j) * d[j];
        z[i] = a;
    }}
    for (int m = 0; m < NC_NM; m++) {{
        real sum = 0;
        for (int i = 0; i < NC_NR; i++) {{
            real v = (z[i] - CEN(s->theta_c, i, m)) * s->inv_sig[i * NC_NM + m];
            diff[i][m] = v;
            sum += v * v;
        }}
        phi[m] = sum;
        smin = rmin(smin, sum);
    }}
    for (int m = 0; m < NC_NM; m++) {{ phi[m] = {exp}(smin - phi[m]); tot += phi[m]; }}
    for (int m = 0; m < NC_NM; m++) phi[m] /= tot;
}}

static real fuzzy_value(const narmax_ctrl_state *s, const real *d) {{
    real diff[NC_NR][NC_NM], phi[NC_NM], u = 0;
    fuzzy_firing(s, d, diff, phi);
    for (int m = 0; m < NC_NM; m++) u += phi[m] * HH(s->theta_c, m);
    return u / NC_C_SU;
}}

static real fuzzy_grads(const narmax_ctrl_state *s, const real *d, real *gd, real *gth) {{
    real diff[NC_NR][NC_NM], phi[NC_NM], dz[NC_NR], ubar = 0;
    const int kc = NC_NR * NC_DIM, kw = NC_NR * NC_DIM + NC_NR * NC_NM, kh = NC_NR * NC_DIM + 2 * NC_NR * NC_NM;
    fuzzy_firing(s, d, diff, phi);
    for (int m = 0; m < NC_NM; m++) ubar += phi[m] * HH(s->theta_c, m);
    for (int i = 0; i < NC_NR; i++) {{
        dz[i] = 0;
        for (int m = 0; m < NC_NM; m++) {{
            real a = phi[m] * (ubar - HH(s->theta_c, m)) * ((real)2 / NC_C_SU) * diff[i][m] * s->inv_sig[i * NC_NM + m];
            dz[i] += a;
            gth[kc + i * NC_NM + m] = -a;
            gth[kw + i * NC_NM + m] = -a * diff[i][m] * s->sigmoid[i * NC_NM + m];
        }}
    }}
    for (int j = 0; j < NC_DIM; j++) gd[j] = 0;
    for (int i = 0; i < NC_NR; i++)
        for (int j = 0; j < NC_DIM; j++) {{
            gth[i * NC_DIM + j] = dz[i] * d[j];
            gd[j] += dz[i] * CC(s->theta_c, i, j);
        }}
    for (int m = 0; m < NC_NM; m++) gth[kh + m] = phi[m] / NC_C_SU;
    return ubar / NC_C_SU;
}}

static real dot(const real *a, const real *b, int n) {{
    real acc = 0;
    for (int i = 0; i < n; i++) acc += a[i] * b[i];
    return acc;
}}

static void regressor(const narmax_ctrl_state *s, real u_k, int measured, real *x) {{
    for (int j = 0; j < NC_NU; j++) x[j] = s->hist[U_LAGS[j]][U] * NC_S_U;
    x[NC_IU0] = u_k * NC_S_U;
    for (int j = 0; j < NC_NY; j++) x[NC_NU + j] = s->hist[Y_LAGS[j]][measured ? Y : YH] * NC_S_Y;
}}

size_t narmax_ctrl_state_size(void) {{ return sizeof(narmax_ctrl_state); }}
void narmax_ctrl_set(narmax_ctrl_state *s, int index, real value) {{
    if (index >= 0 && index < NC_NSET) s->set[index] = value;
}}
real *narmax_ctrl_signals(narmax_ctrl_state *s) {{ return s->sig; }}

void narmax_ctrl_init(narmax_ctrl_state *s) {{
    unsigned char *p = (unsigned char *)s;
    for (size_t i = 0; i < sizeof(*s); i++) p[i] = 0;
    for (int i = 0; i < NC_NP; i++) s->theta_p[i] = THETA_P0[i];
    for (int i = 0; i < NC_NC; i++) s->theta_c[i] = THETA_C0[i];
    for (int i = 0; i < NC_NSET; i++) s->set[i] = SET0[i];
    fuzzy_refresh(s);
}}

/* leakage toward the offline weights, the trust region around them, the consequents' box */
static void protect(narmax_ctrl_state *s) {{
    if (NC_LEAK > 0)
        for (int i = 0; i < NC_NC; i++) s->theta_c[i] -= NC_LEAK * (s->theta_c[i] - THETA_C0[i]);
    if (NC_TRUST > 0) {{
        real n0 = 0, n = 0;
        for (int i = 0; i < NC_NC; i++) {{
            real d = s->theta_c[i] - THETA_C0[i];
            n0 += THETA_C0[i] * THETA_C0[i];
            n += d * d;
        }}
        real radius = NC_TRUST * {sqrt}(n0);
        n = {sqrt}(n);
        if (n > radius) {{
            for (int i = 0; i < NC_NC; i++) s->theta_c[i] = THETA_C0[i] + (s->theta_c[i] - THETA_C0[i]) * (radius / n);
            s->counts[11]++;
        }}
    }}
    fuzzy_project(s);
}}

static void update_switch(narmax_ctrl_state *s, real err) {{
    if (!s->switched && err > NC_SWITCH_K * NC_RMSE) {{
        s->switched = 1;
        s->good_steps = 0;
        for (int r = 1; r <= NC_L; r++) {{
            for (int i = 0; i < NC_NP; i++) GP(s, r)[i] = 0;
            for (int i = 0; i < NC_NC; i++) HY(s, r)[i] = 0;
            s->hist[r][YH] = s->hist[r][Y];
        }}
        s->counts[6]++;
    }} else if (s->switched) {{
        s->good_steps = err < NC_RMSE ? s->good_steps + 1 : 0;
        if (s->good_steps >= NC_SWITCH_BACK) s->switched = 0;
    }}
}}

real narmax_ctrl_step(narmax_ctrl_state *s, real r_k, real y1) {{
    real *sig = s->sig;
    for (int i = 0; i < {nsig_lit}; i++) sig[i] = 0;
    for (int r = NC_L; r >= 1; r--) {{
        for (int c = 0; c < 5; c++) s->hist[r][c] = s->hist[r - 1][c];
        for (int i = 0; i < NC_NP + 3 * NC_NC; i++) s->sens[r][i] = s->sens[r - 1][i];
    }}
    s->hist[1][Y] = y1;
    s->hist[0][R] = r_k;
    real yh1 = s->hist[1][YH];
    int started = s->started;
    if (started) {{
        real de = (s->hist[1][R] - y1) - s->e_last;
        s->noise_ms += ((real)0.5 * de * de - s->noise_ms) / NC_NOISE_TAU;
    }}
    s->e_last = s->hist[1][R] - y1;
    s->e_f += (s->e_last - s->e_f) / NC_NOISE_TAU;
    int learn = NC_ADAPT;
    real noise = {sqrt}(s->noise_ms);
    /* soft dead zone (Theorem 4 slows while the low-passed error is within the noise); pause on large errors */
    real nf = NC_DEAD_ZONE * noise / {sqrt}((real)2 * NC_NOISE_TAU), nf2 = nf * nf, ef2 = s->e_f * s->e_f;
    real soft = nf2 > 0 ? ef2 / (ef2 + nf2) : (real)1;
    int quiet = NC_LEARN_BAND > 0 && {fabs}(s->e_last) > NC_LEARN_BAND * NC_RMSE;

    /* 1. model update (Theorem 2) and the model switch */
    real e_p = yh1 - y1, yh1_post = yh1;
    if (started && NC_MODEL_SWITCH) update_switch(s, {fabs}(e_p));
    if (started && learn && NC_ADAPT_MODEL) {{
        real *g = GP(s, 1), old[NC_NP], b0;
        real bound = (real)2 / (dot(g, g, NC_NP) + NC_EPS);
        real eta = rmin(NC_ETA_BAR_P, NC_ALPHA_P * bound);
        for (int i = 0; i < NC_NP; i++) {{ old[i] = s->theta_p[i]; s->theta_p[i] -= eta * e_p * g[i]; }}
        real y_post = narx_value_gain(s->theta_p, s->x_prev, NC_IU0, &b0);
        if (NC_B0_GUARD && !(NC_B0_LO * NC_B0_OFF <= b0 * NC_S_U && b0 * NC_S_U <= NC_B0_HI * NC_B0_OFF)) {{
            for (int i = 0; i < NC_NP; i++) s->theta_p[i] = old[i];
            s->counts[5]++;
            sig[15] = 1;
        }} else {{
            yh1_post = y_post;
            s->counts[1]++;
            if ({fabs}(y_post - y1) >= {fabs}(e_p)) {{ s->counts[2]++; sig[13] = 1; }}
        }}
        sig[5] = eta;
        sig[6] = bound;
    }}

    /* 2. controller update (Theorem 3) */
    real r1 = s->hist[1][R];
    int check_c = started && learn && NC_ADAPT_CONTROLLER && !quiet;
    if (check_c) {{
        real e_c = (NC_ERROR_PLANT ? y1 : yh1) - r1, *g = HY(s, 1);
        real bound = (real)2 / (dot(g, g, NC_NC) + NC_EPS);
        real eta = rmin(NC_ETA_BAR_C, NC_ALPHA_C * bound);
        for (int i = 0; i < NC_NC; i++) s->theta_c[i] -= eta * e_c * g[i];
        fuzzy_project(s);
        s->counts[3]++;
        sig[7] = eta;
        sig[8] = bound;
    }}

    /* 3. u_F from the feed-forward and recursive inputs (31) */
    real d[NC_DIM], gd[NC_DIM], gth[NC_NC];
    for (int j = 0; j <= NC_CP; j++) d[j] = s->hist[j][R] * NC_C_SY;
    for (int i = 1; i <= NC_CQ; i++) d[NC_CP + i] = s->hist[i][NC_HIST_APPLIED ? U : UF] * NC_C_SU;
    real u_f = fuzzy_grads(s, d, gd, gth);
    real u_prev_new = check_c ? fuzzy_value(s, s->d_prev) : 0;

    /* 4. predictive term and the switch s */
    real e1 = r1 - y1;
    real u_x = NC_PREDICTIVE_PI ? NC_KP_X * e1 + s->integral_x + NC_KI_X * NC_TS * e1 : NC_K1 * e1;
    real u_1 = sat(u_f + u_x), u_2 = sat(u_f);
    if (check_c) {{
        real x[NC_NIN], before = {fabs}(yh1_post - r1), hd[NC_NH];
        for (int i = 0; i < NC_NIN; i++) x[i] = s->x_prev[i];
        x[NC_IU0] = sat(u_prev_new + s->sx_prev) * NC_S_U;
        if ({fabs}(narx_forward(s->theta_p, x, hd) - r1) >= before && before > 0) {{ s->counts[4]++; sig[14] = 1; }}
    }}
    int sw = 1;
    if (NC_SWITCH_S) {{
        real xs[NC_NIN], hd[NC_NH];
        regressor(s, u_1, 1, xs);
        real yh_1 = narx_forward(s->theta_p, xs, hd);
        xs[NC_IU0] = u_2 * NC_S_U;
        real yh_2 = narx_forward(s->theta_p, xs, hd);
        sw = {fabs}(r_k - yh_1) < {fabs}(r_k - yh_2) ? 1 : 0;
        s->secant_valid = {fabs}(u_1 - u_2) > (real)1e-9;
        if (s->secant_valid) s->secant = (yh_1 - yh_2) / (u_1 - u_2);
    }}
    int winding_up = (u_f + u_x > NC_U_HI && e1 > 0) || (u_f + u_x < NC_U_LO && e1 < 0);
    if (NC_PREDICTIVE_PI && sw && !winding_up) s->integral_x += NC_KI_X * NC_TS * e1;

    /* 5. saturation */
    real u_raw = u_f + sw * u_x, u = sat(u_raw);
    int saturated = u != u_raw;

    /* 6. Theorem 4 */
    real du_dw[NC_NC];
    for (int i = 0; i < NC_NC; i++) {{
        real acc = gth[i];
        for (int q = 1; q <= NC_CQ; q++) acc += gd[NC_CP + q] * NC_C_SU * (NC_HIST_APPLIED ? HU(s, q) : HF(s, q))[i];
        du_dw[i] = acc;
    }}
    if (NC_THEOREM4 && sw && started && learn) {{
        if (quiet) {{
            s->counts[10]++;
        }} else {{
            /* through the integral the teaching signal is itself integrated: the bound is 1 / |g|^2, not 2 */
            real teach = NC_TEACH_INTEGRAL ? s->integral_x : u_x;
            real bound = (NC_TEACH_INTEGRAL ? (real)1 : (real)2) / (dot(du_dw, du_dw, NC_NC) + NC_EPS);
            real eta = rmin(NC_ETA_BAR_X, NC_ALPHA_X * soft * bound);
            for (int i = 0; i < NC_NC; i++) s->theta_c[i] += eta * teach * du_dw[i];
        }}
    }}
    if (started && NC_ADAPT && (NC_THEOREM4 || NC_ADAPT_CONTROLLER)) protect(s);

    /* 7. predict yhat_k (30) and advance the sensitivities */
    s->hist[0][U] = u;
    s->hist[0][UF] = u_f;
    for (int i = 0; i < NC_NC; i++) {{ HU(s, 0)[i] = saturated ? 0 : du_dw[i]; HF(s, 0)[i] = du_dw[i]; }}
    real x[NC_NIN], gx[NC_NIN];
    regressor(s, u, s->switched, x);
    real yh = narx_grads(s->theta_p, x, gx, GP(s, 0));
    real gu[NC_NU];
    for (int j = 0; j < NC_NU; j++) gu[j] = gx[j] * NC_S_U;
    if (NC_JAC_DIFFERENCE && s->secant_valid) gu[NC_IU0] = s->secant;
    for (int i = 0; i < NC_NC; i++) {{
        real acc = 0;
        for (int j = 0; j < NC_NU; j++) acc += gu[j] * HU(s, U_LAGS[j])[i];
        HY(s, 0)[i] = acc;
    }}
    if (!s->switched) {{
        real gy[NC_NY];
        for (int j = 0; j < NC_NY; j++) gy[j] = gx[NC_NU + j] * NC_S_Y;
        for (int i = 0; i < NC_NP; i++) {{
            real acc = 0;
            for (int j = 0; j < NC_NY; j++) acc += gy[j] * GP(s, Y_LAGS[j])[i];
            GP(s, 0)[i] += acc;
        }}
        for (int i = 0; i < NC_NC; i++) {{
            real acc = 0;
            for (int j = 0; j < NC_NY; j++) acc += gy[j] * HY(s, Y_LAGS[j])[i];
            HY(s, 0)[i] += acc;
        }}
    }}
    s->hist[0][YH] = yh;
    for (int i = 0; i < NC_NIN; i++) s->x_prev[i] = x[i];
    for (int j = 0; j < NC_DIM; j++) s->d_prev[j] = d[j];
    s->sx_prev = sw * u_x;
    s->started = 1;
    s->counts[0]++;
    s->counts[7] += sw;
    s->counts[8] += sw != s->s_prev;
    s->counts[9] += saturated;
    s->s_prev = sw;
    sig[0] = u_f; sig[1] = u_x; sig[2] = sw; sig[3] = yh; sig[4] = started ? e_p : 0;
    sig[9] = gx[NC_IU0] * NC_S_U;
    sig[10] = s->switched;
    {{
        real a = 0, b = 0;
        for (int i = 0; i < NC_NP; i++) a += s->theta_p[i];
        for (int i = 0; i < NC_NC; i++) b += s->theta_c[i];
        sig[11] = a; sig[12] = b;
        a = 0;
        for (int i = 0; i < NC_NC; i++) a += (s->theta_c[i] - THETA_C0[i]) * (s->theta_c[i] - THETA_C0[i]);
        sig[16] = {sqrt}(a);
    }}
    sig[17] = noise;
    sig[18] = learn && !quiet;
    return u;
}}
"""
