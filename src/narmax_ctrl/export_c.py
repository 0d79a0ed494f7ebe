"""Export the adaptive Case 3 controller as a self-contained C99 library for a microcontroller.

The C step is a real source file, `csrc/narmax_ctrl.c` (with `narmax_ctrl.h`),
a line-by-line transcription of `online/case3.py` (same order of operations),
so in `double` it reproduces the Python loop to rounding; `float` halves the
memory. `generate(ctrl)` adds the two headers it includes, written from an
`AdaptivePredictive` controller: `narmax_ctrl_config.h` (sizes, the options
as compile-time constants, the numeric settings' slots in the state, the
signal slots as named enum values) and `narmax_ctrl_weights.h` (the offline
weights as constant initialisers). All state in one struct, no dynamic
memory, nothing from libc beyond `math.h`.

    narmax_ctrl_state s;
    narmax_ctrl_init(&s);
    every period:  u_k = narmax_ctrl_step(&s, r_k, y_km1);   (r_k: target of the next sample)
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from .controllers.base import Controller, Observation
from .models.kinds import model_kind
from .online.case3 import SIGNALS, AdaptivePredictive, summarize
from .online.jacobians import FuzzyJacobian

log = logging.getLogger(__name__)

CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"]

#: the event counters of `narmax_ctrl_state.counts`, in the order of the header's enum (`online.case3.COUNTS`)
COUNTS = ("steps", "model_updates", "post_fail_P", "controller_updates", "post_fail_C", "b0_rejected", "switches",
          "s_on", "s_toggles", "saturated", "paused", "trust_projections", "reference_jumps",
          "theorem4_updates")  # fmt: skip

#: the numeric online settings kept in the state (changeable per instance with `narmax_ctrl_set`), in order
RUNTIME = ("alpha_P", "alpha_C", "alpha_X", "eta_bar_P", "eta_bar_C", "eta_bar_X", "eps", "K1", "Kp_X", "Ki_X",
           "switch_k", "switch_back_steps", "b0_lo", "b0_hi", "rmse", "b0_offline", "leak", "trust_radius",
           "learn_band", "dead_zone", "noise_tau", "jump_k", "jump_hold", "soft_start",
           "dead_zone_whiteness")  # fmt: skip


#: the C name of each runtime setting (`NC_<name>`)
MACRO = {"alpha_P": "ALPHA_P", "alpha_C": "ALPHA_C", "alpha_X": "ALPHA_X", "eta_bar_P": "ETA_BAR_P",
         "eta_bar_C": "ETA_BAR_C", "eta_bar_X": "ETA_BAR_X", "eps": "EPS", "K1": "K1", "Kp_X": "KP_X", "Ki_X": "KI_X",
         "switch_k": "SWITCH_K", "switch_back_steps": "SWITCH_BACK", "b0_lo": "B0_LO", "b0_hi": "B0_HI",
         "rmse": "RMSE", "b0_offline": "B0_OFF", "leak": "LEAK", "trust_radius": "TRUST", "learn_band": "LEARN_BAND",
         "dead_zone": "DEAD_ZONE", "noise_tau": "NOISE_TAU", "jump_k": "JUMP_K", "jump_hold": "JUMP_HOLD",
         "soft_start": "SOFT_START", "dead_zone_whiteness": "DZ_WHITENESS"}  # fmt: skip


def runtime_values(ctrl: AdaptivePredictive) -> list[float]:
    """The values of `RUNTIME` for a controller."""
    s = ctrl.s
    named = {"b0_lo": s.b0_band[0], "b0_hi": s.b0_band[1], "rmse": ctrl.rmse, "b0_offline": ctrl.b0_offline}
    return [float(named[k]) if k in named else float(getattr(s, k)) for k in RUNTIME]


def _array(values: np.ndarray, fmt: str, suffix: str) -> str:
    items = [format(float(v), fmt) + suffix for v in np.ravel(values)]
    rows = [", ".join(items[i : i + 4]) for i in range(0, len(items), 4)]
    return "{\n    " + ",\n    ".join(rows) + "\n}"


def _config_header(ctrl: AdaptivePredictive, dtype: str) -> tuple[str, str]:
    """The generated `narmax_ctrl_config.h` (sizes, options, settings, math, signal slots) and
    `narmax_ctrl_weights.h` (the lags, the offline weights and the settings' initial values)."""
    s, P, C = ctrl.s, ctrl.model0, ctrl.ctrl0
    kind = model_kind(P)
    Pj, Cj, terms = kind.jacobian(P), FuzzyJacobian(C), kind.c_terms(P)
    nu, ny = len(P.u_lags), len(P.y_lags)
    L = max(max(C.q, max(P.u_lags)), max(P.y_lags), C.p)
    single = dtype == "float"
    lit, fmt, suffix = ("{:.9e}f", ".9e", "f") if single else ("{:.17g}", ".17g", "")
    consts = {
        "NH": terms.hidden, "ND": terms.factors,
        "NIN": nu + ny, "NU": nu, "NY": ny, "NP": Pj.theta.size,
        "NR": C.n, "NM": C.M, "DIM": C.dim, "CP": C.p, "CQ": C.q, "NC": Cj.theta.size, "L": L,
        "IU0": P.u_lags.index(0), "NSIG": len(SIGNALS), "NSET": len(RUNTIME),
    }  # fmt: skip
    echo = ctrl.echo
    if echo is not None:  # the plant's echo the model carries (online/echo.py): its history and schedule
        consts["ECHO_N"] = echo.span + 2
    flags = {
        "ADAPT_MODEL": s.adapt_model, "ADAPT_CONTROLLER": s.adapt_controller, "PREDICTIVE_PI": s.predictive == "pi",
        "SWITCH_S": s.switch_s, "ERROR_PLANT": s.controller_error == "plant", "HIST_APPLIED": s.ctrl_hist == "applied",
        "JAC_DIFFERENCE": s.plant_jacobian == "difference", "THEOREM4": s.theorem4, "MODEL_SWITCH": s.model_switch,
        "POLY": terms.poly, "B0_GUARD": s.b0_guard, "ADAPT": s.adapt, "TEACH_INTEGRAL": s.teach == "integral",
        "KEEP_BACKLOG": s.keep_backlog, "ECHO": echo is not None,
    }  # fmt: skip
    reals = {"TS": ctrl.Ts, "S_U": P.S_u, "S_Y": P.S_y, "U_LO": ctrl.u_lo, "U_HI": ctrl.u_hi,
             "FLOOR": C.width_floor, "C_SU": C.S_u, "C_SY": C.S_y}  # fmt: skip
    if echo is not None:
        q = echo.schedule
        reals |= {"ZETA": echo.zeta, "TAU0": q.tau0, "TAU1": q.tau1, "OMEGA": q.omega, "PHI": q.phi}
    maths = {name: name + ("f" if single else "") for name in ("fabs", "tanh", "exp", "log1p", "sqrt", "sin", "pow")}
    lines = [
        "/* narmax_ctrl_config.h: generated by narmax-ctrl's export-c for one trained Case 3 controller. */",
        "#ifndef NARMAX_CTRL_CONFIG_H", "#define NARMAX_CTRL_CONFIG_H", "#include <math.h>", "",
        f"typedef {dtype} real;", "",
        *(f"#define NC_{k} {v}" for k, v in consts.items()),
        *(f"#define NC_{k} {int(v)}" for k, v in flags.items()),
        *(f"#define NC_{k} ((real){lit.format(float(v))})" for k, v in reals.items()),
        *(f"#define NC_{m.upper()} {f}" for m, f in maths.items()),
        "", "/* the numeric online settings, kept in the state: narmax_ctrl_set(s, index, value) */",
        *(f"#define NC_{MACRO[k]} (s->set[{i}])  /* {k} */" for i, k in enumerate(RUNTIME)),
        "", "/* slots of narmax_ctrl_state.sig (narmax_ctrl.online.case3.SIGNALS) */", "enum {",
        *(f"    NC_SIG_{name.upper()} = {i}," for i, name in enumerate(SIGNALS)), "};", "", "#endif", "",
    ]  # fmt: skip

    weights = "\n".join([
        "/* narmax_ctrl_weights.h: generated by narmax-ctrl's export-c; included by narmax_ctrl.c only. */",
        f"static const int U_LAGS[NC_NU] = {{{', '.join(str(i) for i in P.u_lags)}}};",
        f"static const int Y_LAGS[NC_NY] = {{{', '.join(str(j) for j in P.y_lags)}}};",
        f"static const real THETA_P0[NC_NP] = {_array(Pj.theta, fmt, suffix)};",
        *terms.weights,
        f"static const real THETA_C0[NC_NC] = {_array(Cj.theta, fmt, suffix)};",
        f"static const real SET0[NC_NSET] = {_array(np.array(runtime_values(ctrl)), fmt, suffix)};", "",
    ])  # fmt: skip
    return "\n".join(lines), weights


def generate(ctrl: AdaptivePredictive, dtype: str = "double") -> dict[str, str]:
    """The C library for `ctrl` at its initial (offline) weights: file name -> text.

    `narmax_ctrl.h` / `narmax_ctrl.c` are the package's C sources as they are; the two headers they
    include are generated from the controller."""
    if dtype not in ("double", "float"):
        raise ValueError(f"dtype must be 'double' or 'float' (got {dtype!r})")
    config, weights = _config_header(ctrl, dtype)
    return {"narmax_ctrl_config.h": config, "narmax_ctrl_weights.h": weights,
            "narmax_ctrl.h": c_source("narmax_ctrl.h"), "narmax_ctrl.c": c_source("narmax_ctrl.c")}  # fmt: skip


def c_source(name: str) -> str:
    """One of the package's C files (`narmax_ctrl/csrc/`)."""
    return (resources.files("narmax_ctrl") / "csrc" / name).read_text()


def write(ctrl: AdaptivePredictive, out_dir: Path, dtype: str = "double") -> list[Path]:
    """The library's four files into `out_dir`; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in generate(ctrl, dtype).items():
        paths.append(out_dir / name)
        paths[-1].write_text(text)
    return paths


def export(ctrl: AdaptivePredictive, out_dir: Path, dtype: str = "double") -> dict:
    """The controller's C library into `out_dir`, compiled beside it when a compiler is there; a report."""
    paths = write(ctrl, out_dir, dtype)
    size = 8 if dtype == "double" else 4
    report = {"header": str(out_dir / "narmax_ctrl.h"), "source": str(out_dir / "narmax_ctrl.c"),
              "dtype": dtype, "compiler": compiler(), "files": sorted(p.name for p in paths),
              "constant_bytes": (ctrl.P.theta.size + ctrl.C.theta.size) * size, "state_bytes": None}  # fmt: skip
    if report["compiler"]:
        with tempfile.TemporaryDirectory() as tmp:
            for path in paths:  # built beside, so the firmware folder gets no build products
                shutil.copy(path, tmp)
            lib = ctypes.CDLL(str(compile_shared(Path(tmp))))
            lib.narmax_ctrl_state_size.restype = ctypes.c_size_t
            report["state_bytes"] = int(lib.narmax_ctrl_state_size())
    return report


def compiler() -> str | None:
    """The system C compiler, if any."""
    return shutil.which("gcc") or shutil.which("cc")


def compile_shared(
    folder: Path,
    extra: list[str] | None = None,
    sources: tuple[str, ...] = ("narmax_ctrl.c",),
    name: str = "libnarmax_ctrl.so",
) -> Path:
    """Build `sources` in `folder` into the shared library `name` (warnings are errors)."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (gcc or cc) found on PATH")
    lib = folder / name
    srcs = [str(folder / src) for src in sources]
    cmd = [cc, *CFLAGS, "-fPIC", "-shared", *(extra or []), *srcs, "-o", str(lib), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"C compilation failed:\n{res.stderr}")
    return lib


def cached_library(ctrl: AdaptivePredictive, dtype: str, build_dir: Path) -> Path:
    """The shared library of `ctrl`'s C step, compiled once into `build_dir/<hash of the sources, compiler and
    flags>/` and reused by every later run of the same controller. Built in a folder of its own and renamed
    into place, so runs started together never load a half-written library."""
    files = generate(ctrl, dtype)
    key = hashlib.sha256("\0".join([*files.values(), str(compiler()), *CFLAGS]).encode()).hexdigest()[:16]
    folder = Path(build_dir) / key
    lib = folder / "libnarmax_ctrl.so"
    if lib.is_file():
        return lib
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=folder.parent))
    try:
        write(ctrl, tmp, dtype)
        compile_shared(tmp)
        try:
            os.rename(tmp, folder)
        except OSError:  # another run put it there first
            if not lib.is_file():
                raise
        else:
            log.info("compiled the C step into %s", folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return lib


class CStep(Controller):
    """The compiled Case 3 step behind the `Controller` interface (`online.backend=c`, or `auto` with a C
    compiler): the same `signals()` and `summary()` as the Python step it was exported from."""

    signal_names = SIGNALS

    def __init__(self, ctrl: AdaptivePredictive, dtype: str = "double", build_dir: Path | None = None) -> None:
        """`build_dir`: the library's cache (`cached_library`); None: built in a temporary folder, removed once
        the library is loaded."""
        super().__init__(ctrl.Ts)
        if build_dir is None:
            with tempfile.TemporaryDirectory(prefix="narmax_ctrl_c_") as tmp:
                self.lib = ctypes.CDLL(str(cached_library(ctrl, dtype, Path(tmp))))
            self._dir = None
        else:
            path = cached_library(ctrl, dtype, Path(build_dir))
            self._dir = path.parent
            self.lib = ctypes.CDLL(str(path))
        real = ctypes.c_double if dtype == "double" else ctypes.c_float
        self.lib.narmax_ctrl_state_size.restype = ctypes.c_size_t
        self.lib.narmax_ctrl_step.restype = real
        self.lib.narmax_ctrl_step.argtypes = [ctypes.c_void_p, real, real]
        self.lib.narmax_ctrl_signals.restype = ctypes.POINTER(real)
        self.lib.narmax_ctrl_signals.argtypes = [ctypes.c_void_p]
        self.lib.narmax_ctrl_counts.restype = ctypes.POINTER(ctypes.c_long)
        self.lib.narmax_ctrl_counts.argtypes = [ctypes.c_void_p]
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
        self._counts = np.ctypeslib.as_array(self.lib.narmax_ctrl_counts(self._ptr), shape=(len(COUNTS),))

    def step(self, obs: Observation) -> float:
        return self._step(self._ptr, obs.r, obs.y_prev)

    def signals(self) -> np.ndarray:
        return self._sig.astype(float)

    def summary(self) -> dict[str, float | int]:
        return summarize(dict(zip(COUNTS, self._counts.tolist(), strict=True)))
