"""The exported C step against the Python Case 3 loop (double: 1e-9; float: a documented tolerance)."""

import ctypes
import re

import numpy as np
import pytest

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import export_c
from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.controllers import Observation
from narmax_ctrl.online import AdaptivePredictive, Case3Settings
from narmax_ctrl.online.case3 import COUNTS
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Reference, Sine

pytestmark = pytest.mark.skipif(export_c.compiler() is None, reason="no C compiler (gcc or cc) on PATH")
Ts, N = 1e-4, 2500


@pytest.fixture(scope="module")
def trained(stages):
    """The default offline stage: a well-conditioned loop, where rounding does not grow.

    (With a badly trained model the loop is close to chaotic: last-bit differences between NumPy's and
    C's summation orders grow until the discrete switch s decides differently.)
    """
    return stages.result("default")


@pytest.fixture
def case3(trained):
    def make(**settings):
        m = trained.metrics
        return AdaptivePredictive(Ts, trained.model, trained.controller, Case3Settings(**settings), (-1.0, 1.0),
                                  m["model"]["one_step_rmse"], m["controller_structure"]["b0"])  # fmt: skip

    return make


def loop(controller):
    return run(BuckConverter(Ts), controller, Sine(), TimeGrid(Ts, Ts, N * Ts), -1.0, 1.0, 1e3)


PAPER = Case3Settings.paper
VARIANTS = [
    {},
    {"teach": "u_X", "alpha_X": 0.1, "leak": 0.0},
    {"trust_radius": 0.005, "leak": 0.0},
    {"dead_zone": 2.0, "learn_band": 0.2, "noise_tau": 50},
    {"keep_backlog": False, "learn_band": 0.2},
    {"dead_zone": 1.0, "dead_zone_whiteness": 0.0},
    {"adapt": False},
    {"adapt_controller": True, "adapt_model": True, "leak": 3e-3},
    PAPER(),
    PAPER(predictive="pi", switch_s=False),
    PAPER(plant_jacobian="difference"),
    PAPER(theorem4=True, switch_s=False),
    PAPER(ctrl_hist="u_F", controller_error="model"),
    PAPER(adapt_model=False, b0_guard=False, switch_k=1.0, switch_back_steps=5),
]


def _name(s) -> str:
    """A test id: the changed keys (from the defaults, or from the paper preset)."""
    if isinstance(s, dict):
        return ",".join(f"{k}={v}" for k, v in s.items()) or "default"
    return ",".join(["paper", *(f"{k}={v}" for k, v in s.__dict__.items() if getattr(PAPER(), k) != v)])


def test_double_matches_the_python_loop_in_closed_loop(tmp_path, case3):
    """The default configuration, each with its own plant: u_k within 1e-9 over 2,500 steps."""
    py = loop(case3())
    cl = loop(export_c.CStep(case3(), "double", build_dir=tmp_path))
    assert np.max(np.abs(py.u - cl.u)) < 1e-9
    assert np.max(np.abs(py.signals - cl.signals)) < 1e-6 * max(1.0, np.max(np.abs(py.signals)))
    assert np.ptp(py.u) > 0.1  # the controller is doing something


#: variants whose own adaptation amplifies a rounding difference on the default stage, with the steps they are
#: compared over: the paper's step with the model's error and `u_F` history (one update of each network per
#: step, `s` toggling on 44 % of them) grows a 1e-15 difference of its states about 1.45x a step from step 54
CHAOTIC_STEPS = {"paper,controller_error=model,ctrl_hist=u_F": 80}


@pytest.mark.parametrize("settings", VARIANTS, ids=_name)
def test_every_option_matches_step_by_step(tmp_path, case3, settings):
    """Lock-step on one plant: both steps see the same (r_k, y_{k-1}); u_k within 1e-9 over 1,000 steps
    (`CHAOTIC_STEPS`: over the steps before rounding has grown)."""
    kw = settings if isinstance(settings, dict) else settings.__dict__
    steps = CHAOTIC_STEPS.get(_name(settings), 1000)
    assert lockstep(case3(**kw), export_c.CStep(case3(**kw), "double", build_dir=tmp_path), steps) < 1e-9


class Jumps(Reference):
    """12 + 4 sin 30t from rest (a jump at t = 0), then down by 3 V at 60 ms: two reference jumps."""

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        return 12.0 + 4.0 * np.sin(30.0 * t) - 3.0 * (t >= 0.06)


@pytest.mark.parametrize("settings", [{}, {"soft_start": 0.0}, {"jump_hold": 5e-3, "soft_start": 5e-4},
                                      {"adapt": False}, {"jump_hold": 0.0}, {"keep_backlog": False}],
                         ids=_name)  # fmt: skip
def test_reference_jumps_match_step_by_step(tmp_path, case3, settings):
    """The learning hold and the soft start after a reference jump: u_k within 1e-9 over 1,000 steps."""
    py, c = case3(**settings), export_c.CStep(case3(**settings), "double", build_dir=tmp_path)
    assert lockstep(py, c, 1000, Jumps()) < 1e-9
    assert py.summary()["reference_jumps"] == 2


def lockstep(py, c, steps: int, ref: Reference | None = None) -> float:
    """The largest |u_py - u_c| when the Python and C steps see the same (r_k, y_{k-1}) of one buck
    converter driven by the Python step."""
    plant, ref = BuckConverter(Ts), ref or Sine()
    y, worst = plant.reset(), 0.0
    for k in range(steps):
        obs = Observation(k, k * Ts, float(ref(np.array([(k + 1) * Ts]))[0]), 0.0, y, plant.state, 0.0)
        u_py, u_c = py.step(obs), c.step(obs)
        worst = max(worst, abs(u_py - u_c))
        y = plant.step(u_py)
    return worst


def test_double_matches_on_the_same_inputs(tmp_path, case3):
    """Open loop: the recorded (r_k, y_{k-1}) of a Python run fed to the C step give the same u_k."""
    py_ctrl = case3()
    traj = loop(py_ctrl)
    c = export_c.CStep(case3(), "double", build_dir=tmp_path)
    r = Sine()(np.arange(1, N + 1) * Ts)
    y_prev = np.concatenate(([0.0], traj.y[:-1]))
    u = np.array([c._step(c._ptr, r[k], y_prev[k]) for k in range(N)])
    assert np.max(np.abs(u - traj.u)) < 1e-9


def test_float_stays_within_its_tolerance(tmp_path, case3):
    """Single precision over 2,500 adapted steps: the same discrete decisions (switches, updates, pauses) but
    for one that falls on its threshold and flips (each count within 1), u within 5e-3 of the double loop's
    where a decision falls one sample apart, sum|e| within 1 %."""
    py_ctrl, c_ctrl = case3(), export_c.CStep(case3(), "float", build_dir=tmp_path)
    py, cl = loop(py_ctrl), loop(c_ctrl)
    c, p = c_ctrl.summary(), py_ctrl.summary()
    assert c.keys() == p.keys() and all(abs(c[k] - p[k]) <= 1 for k in c if k in COUNTS)
    u_c = np.r_[cl.u[:1], cl.u, cl.u[-1:]]
    one_sample_apart = np.min(np.abs(py.u - np.stack([u_c[:-2], u_c[1:-1], u_c[2:]])), axis=0)
    assert one_sample_apart.max() < 5e-3
    e_py, e_c = np.sum(np.abs(py.r - py.y)), np.sum(np.abs(cl.r - cl.y))
    assert e_c == pytest.approx(e_py, rel=0.01)


def test_library_is_self_contained_and_static(tmp_path, case3):
    export_c.write(case3(), tmp_path)
    src = "".join(f.read_text() for f in tmp_path.glob("narmax_ctrl*.[ch]"))
    includes = {line.split()[1] for line in src.splitlines() if line.startswith("#include")}
    generated = {'"narmax_ctrl_config.h"', '"narmax_ctrl_weights.h"'}
    assert includes == {"<math.h>", "<stddef.h>", '"narmax_ctrl.h"', *generated}
    assert not re.search(r"\{[A-Za-z_]\w*\}", src)  # no template placeholder left ({{1}, {2}} is C)
    assert "malloc" not in src and "printf" not in src
    lib = ctypes.CDLL(str(export_c.compile_shared(tmp_path)))  # -Wall -Wextra -Werror
    lib.narmax_ctrl_state_size.restype = ctypes.c_size_t
    assert 1000 < lib.narmax_ctrl_state_size() < 20_000


@pytest.fixture(scope="module")
def echo_case3(trained):
    """Case 3 on the default offline stage, whose model carries the plant's echo (`offline.model.echo=plant`)."""
    off = trained
    assert off.echo is not None

    def make(**settings):
        return AdaptivePredictive.from_offline(off, Case3Settings(**settings), (-1.0, 1.0), Ts)

    return make


@pytest.mark.parametrize("settings", [{}, {"adapt": False}, PAPER()], ids=_name)
def test_echo_matches_step_by_step(tmp_path, echo_case3, settings):
    """The echo's history, schedule and maps in C: u_k within 1e-9 over 1,000 steps (the delay sweeps
    from 10 ms through its maximum: every tap of the history is used)."""
    kw = settings if isinstance(settings, dict) else settings.__dict__
    py, c = echo_case3(**kw), export_c.CStep(echo_case3(**kw), "double", build_dir=tmp_path)
    assert lockstep(py, c, 1000) < 1e-9
    assert np.max(np.abs(py.signals() - c.signals())) < 1e-6 * max(1.0, np.max(np.abs(py.signals())))


def test_echo_in_closed_loop_double_and_float(tmp_path, echo_case3):
    py = loop(echo_case3())
    cd = loop(export_c.CStep(echo_case3(), "double", build_dir=tmp_path))
    cf = loop(export_c.CStep(echo_case3(), "float", build_dir=tmp_path))
    assert np.max(np.abs(py.u - cd.u)) < 1e-9
    assert np.max(np.abs(py.signals - cd.signals)) < 1e-6 * max(1.0, np.max(np.abs(py.signals)))
    assert np.max(np.abs(py.u - cf.u)) < 5e-3
    e_py, e_f = np.sum(np.abs(py.r - py.y)), np.sum(np.abs(cf.r - cf.y))
    assert e_f == pytest.approx(e_py, rel=0.01)
    # the yhat signal is the prediction of the output (the echo added back), not of the undelayed part
    yhat = py.signals[500:, list(py.signal_names).index("yhat")]
    assert np.sqrt(np.mean((yhat - py.y[500:]) ** 2)) < 0.01 * np.std(py.y)
