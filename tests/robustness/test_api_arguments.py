"""Every public constructor and function of `narmax_ctrl` checks its arguments before any work: a bad value is
a `TypeError` (wrong kind) or `ValueError` (out of range) whose message names the argument."""

from __future__ import annotations

import math

import numpy as np
import pytest

import narmax_ctrl as nc

NAN, INF = math.nan, math.inf
#: values no number argument accepts (TypeError), and none a finite one does (ValueError)
NOT_NUMBERS = ["1", None, True, [1.0], {}]
NOT_FINITE = [NAN, INF, -INF]


def pi() -> nc.DiscretePI:
    return nc.DiscretePI(1e-4)


def loop(**kw):
    args = {"plant": nc.BuckConverter(1e-4), "controller": pi(), "reference": nc.Sine(), "duration": 1e-3} | kw
    return nc.run_closed_loop(**args)


def short_traj() -> nc.Trajectory:
    return loop(reference=nc.Step(), duration=2e-3)


def oracle_parts() -> dict:
    return {"Ts": 1e-4, "plant": nc.BuckConverter(1e-4), "reference": nc.Sine()}


def train_parts() -> dict:
    return {"plant": nc.BuckConverter(1e-4), "reference": nc.Sine(), "settings": nc.OfflineSettings(),
            "out_dir": "unused"}  # fmt: skip


def case3_parts() -> dict:
    return {"Ts": 1e-4, "model": nc.NarxPlant(), "controller": nc.FuzzyController(), "settings": nc.Case3Settings(),
            "u_bounds": (-1.0, 1.0), "rmse_one_step": 0.01, "b0_offline": 10.0}  # fmt: skip


#: (what, call with one keyword changed, the good keywords) per public constructor and function
CALLS = {
    "BuckConverter": (lambda **kw: nc.BuckConverter(**({"Ts": 1e-4} | kw))),
    "HeatedTank": (lambda **kw: nc.HeatedTank(**kw)),
    "DiscretePI": (lambda **kw: nc.DiscretePI(**({"Ts": 1e-4} | kw))),
    "SingleNeuron": (lambda **kw: nc.SingleNeuron(**({"Ts": 1e-4} | kw))),
    "TSFuzzyIntegral": (lambda **kw: nc.TSFuzzyIntegral(**({"Ts": 1e-4} | kw))),
    "QuasiStaticInverse": (lambda **kw: nc.QuasiStaticInverse(**(oracle_parts() | kw))),
    "Sine": (lambda **kw: nc.Sine(**kw)),
    "Step": (lambda **kw: nc.Step(**kw)),
    "Tabulated": (lambda **kw: nc.Tabulated(**({"t": [0.0, 1.0], "r": [0.0, 1.0]} | kw))),
    "TimeGrid": (lambda **kw: nc.TimeGrid(**({"Ts": 1e-4, "report_dt": 1e-4, "duration": 1.0} | kw))),
    "Case3Settings": (lambda **kw: nc.Case3Settings(**kw)),
    "OfflineSettings": (lambda **kw: nc.OfflineSettings(**kw)),
    "NarxPlant": (lambda **kw: nc.NarxPlant(**kw)),
    "PolyNarx": (lambda **kw: nc.PolyNarx(**({"u_lags": [0], "y_lags": [1], "terms": [[0], [1]]} | kw))),
    "FuzzyController": (lambda **kw: nc.FuzzyController(**kw)),
    "AdaptivePredictive": (lambda **kw: nc.AdaptivePredictive(**(case3_parts() | kw))),
    "run_closed_loop": loop,
    "tracking_metrics": (lambda **kw: nc.tracking_metrics(**({"traj": short_traj()} | kw))),
    "train_offline": (lambda **kw: nc.train_offline(**(train_parts() | kw))),
    "identify": (lambda **kw: nc.identify(**({"u": np.zeros(100), "y": np.zeros(100), "Ts": 0.01} | kw))),
    "IdentifiedModel": (lambda **kw: nc.IdentifiedModel(**({"model": nc.NarxPlant(), "Ts": 0.01} | kw))),
}

T, V = TypeError, ValueError
#: (callable, argument, bad values, the error they raise): numbers first
NUMBERS = [
    ("BuckConverter", "Ts", [*NOT_FINITE, 0.0, -1e-4]),
    ("BuckConverter", "noise_std", [*NOT_FINITE, -1.0]),
    ("BuckConverter", "history_dt", [*NOT_FINITE, 0.0, -1.0]),
    ("BuckConverter", "L", [*NOT_FINITE, 0.0, -1.0]),
    ("BuckConverter", "zeta", [*NOT_FINITE, 1.0, -0.1]),
    ("BuckConverter", "delay_rtol", [*NOT_FINITE, 0.0, 1.0]),
    ("HeatedTank", "Ts", [*NOT_FINITE, 0.0, -2.0]),
    ("HeatedTank", "tau", [*NOT_FINITE, 0.0, -60.0]),
    ("HeatedTank", "K", [*NOT_FINITE, 0.0]),
    ("HeatedTank", "T_a", NOT_FINITE),
    ("HeatedTank", "c", [*NOT_FINITE, -0.1]),
    ("HeatedTank", "delay", [*NOT_FINITE, -1.0]),
    ("HeatedTank", "noise_std", [*NOT_FINITE, -1.0]),
    ("DiscretePI", "Ts", [*NOT_FINITE, 0.0, -1e-4]),
    ("DiscretePI", "Kp", [*NOT_FINITE, -0.1]),
    ("DiscretePI", "Ki", [*NOT_FINITE, -1.0]),
    ("SingleNeuron", "eta", [*NOT_FINITE, 0.0]),
    ("SingleNeuron", "P2", [*NOT_FINITE, -1.0]),
    ("SingleNeuron", "a0", NOT_FINITE),
    ("SingleNeuron", "phi0", NOT_FINITE),
    ("TSFuzzyIntegral", "premise_lo", [*NOT_FINITE, 30.0, 100.0]),
    ("TSFuzzyIntegral", "premise_hi", NOT_FINITE),
    ("QuasiStaticInverse", "Ts", [*NOT_FINITE, 0.0]),
    ("Sine", "amplitude", NOT_FINITE),
    ("Sine", "omega", [*NOT_FINITE, 0.0, -30.0]),
    ("Sine", "offset", NOT_FINITE),
    ("Sine", "phase", NOT_FINITE),
    ("Step", "initial", NOT_FINITE),
    ("Step", "final", NOT_FINITE),
    ("Step", "time", [*NOT_FINITE, -0.1]),
    ("TimeGrid", "Ts", [*NOT_FINITE, 0.0, -1e-4]),
    ("TimeGrid", "report_dt", [*NOT_FINITE, 0.0]),
    ("TimeGrid", "duration", [*NOT_FINITE, 0.0, -1.0]),
    ("Case3Settings", "alpha_P", [*NOT_FINITE, 0.0, 1.0]),
    ("Case3Settings", "eta_bar_C", [*NOT_FINITE, 0.0]),
    ("Case3Settings", "leak", [*NOT_FINITE, -1e-3, 1.0]),
    ("Case3Settings", "jump_hold", [*NOT_FINITE, -1.0]),
    ("Case3Settings", "Ki_X", NOT_FINITE),
    ("NarxPlant", "S_u", [*NOT_FINITE, 0.0, -1.0]),
    ("NarxPlant", "S_y", [*NOT_FINITE, 0.0]),
    ("PolyNarx", "S_y", [*NOT_FINITE, 0.0]),
    ("FuzzyController", "S_u", [*NOT_FINITE, 0.0]),
    ("FuzzyController", "width_floor", [*NOT_FINITE, 0.0, -0.05]),
    ("AdaptivePredictive", "Ts", [*NOT_FINITE, 0.0]),
    ("AdaptivePredictive", "rmse_one_step", [*NOT_FINITE, 0.0, -1.0]),
    ("AdaptivePredictive", "b0_offline", [*NOT_FINITE, 0.0]),
    ("run_closed_loop", "duration", [*NOT_FINITE, 0.0, -1.0]),
    ("run_closed_loop", "report_dt", [*NOT_FINITE, 0.0, -1e-4]),
    ("run_closed_loop", "y_bound", [NAN, 0.0, -1.0, -INF]),
    ("tracking_metrics", "settle_s", [*NOT_FINITE, -1.0]),
    ("tracking_metrics", "u_min", [*NOT_FINITE, 1.0, 2.0]),
    ("tracking_metrics", "u_max", NOT_FINITE),
    ("identify", "Ts", [*NOT_FINITE, 0.0, -0.01]),
    ("IdentifiedModel", "Ts", [*NOT_FINITE, 0.0]),
]
#: counts (integers: a float, a bool or a string is refused)
COUNTS = [
    ("OfflineSettings", "seed", [-1, 2**32, 2**70]),
    ("OfflineSettings", "threads", [0, -1, 1025]),
    ("NarxPlant", "hidden", [0, -3]),
    ("FuzzyController", "p", [-1]),
    ("FuzzyController", "q", [0]),
    ("FuzzyController", "n", [0]),
    ("FuzzyController", "M", [0, -5]),
    ("Case3Settings", "switch_back_steps", [0]),
    ("Case3Settings", "noise_tau", [0]),
    ("BuckConverter", "seed", [-1, 2**32]),
    ("HeatedTank", "seed", [-1]),
]
NOT_COUNTS = ["3", 2.5, 3.0, True, NAN, [3]]
#: bound pairs
PAIRS = [
    ("DiscretePI", "u_bounds"),
    ("FuzzyController", "u_bounds"),
    ("OfflineSettings", "u_bounds"),
    ("AdaptivePredictive", "u_bounds"),
    ("run_closed_loop", "u_bounds"),
]
BAD_PAIRS = [((1.0, -1.0), V), ((1.0, 1.0), V), ((NAN, 1.0), V), ((-1.0, INF), V), ((0.0, NAN), V), ((-1.0,), V),
             ((-1.0, 0.0, 1.0), V), ("ab", T), (None, T), (1.0, T), (("-1", "1"), T), ((None, 1.0), T)]  # fmt: skip
#: other kinds: the argument, bad values and the error each raises
OTHERS = [
    ("BuckConverter", "integrator", [("rk4", V), (None, T), (1, T)]),
    ("BuckConverter", "uncertainty", [(1, T), ("yes", T), (None, T)]),
    ("BuckConverter", "delay", [(0, T), ("no", T)]),
    ("BuckConverter", "x0", [((0.0,), V), ((0.0, NAN), V), (("0", "0"), T), (None, T)]),
    ("BuckConverter", "load_step", [((1.0, -4.0), V), ((-1.0, 4.0), V), ((1.0, NAN), V), ((1.0,), V)]),
    ("BuckConverter", "params", [({"L": 1e-4}, T), ("default", T)]),
    ("TSFuzzyIntegral", "premise", [("u", V), (None, T), (0, T)]),
    (
        "TSFuzzyIntegral",
        "K1",
        [(((1.0, 2.0),), V), (((1.0, 2.0), (1.0, NAN)), V), ((("a", 1.0), (1.0, 2.0)), T), (None, T)],
    ),
    ("TSFuzzyIntegral", "K2", [((1.0,), V), ((1.0, INF), V), (None, T)]),
    ("QuasiStaticInverse", "reference", [(None, T), (lambda t: t, T), (12.0, T)]),
    ("QuasiStaticInverse", "plant", [(None, T), (nc.HeatedTank(), T)]),
    ("Tabulated", "t", [([0.0, NAN], V), ([1.0], V), ([[0.0, 1.0]], V), (["a", "b"], T), (None, T)]),
    ("Tabulated", "r", [([0.0, INF], V), ([0.0, 1.0, 2.0], V), ("ab", T)]),
    ("Case3Settings", "adapt", [(1, T), ("true", T), (None, T)]),
    ("Case3Settings", "predictive", [("pid", V), (None, T)]),
    ("Case3Settings", "b0_band", [((2.0, 0.5), V), ((0.5,), V), (None, T)]),
    ("OfflineSettings", "progress", [(1, T), ("no", T)]),
    ("OfflineSettings", "model", [({}, T), (None, T)]),
    ("OfflineSettings", "excitation", [("blocks", T)]),
    ("NarxPlant", "u_lags", [([-1, 0], V), ([0, 0], V), ([], V), ([0.5], T), ("01", T), (None, T)]),
    ("NarxPlant", "y_lags", [([0], V), ([1, 1], V), ([True], T)]),
    ("NarxPlant", "activation", [("gelu", V), (None, T)]),
    ("PolyNarx", "terms", [([], V), ([[5]], V)]),
    ("FuzzyController", "generator", [(0, T), ("seed", T)]),
    ("AdaptivePredictive", "model", [(None, T), ("model", T)]),
    ("AdaptivePredictive", "controller", [(None, T), (nc.NarxPlant(), T)]),
    ("AdaptivePredictive", "settings", [(None, T), ({}, T)]),
    ("run_closed_loop", "plant", [(None, T), ("buck", T)]),
    ("run_closed_loop", "controller", [(None, T), (lambda obs: 0.0, T)]),
    ("run_closed_loop", "reference", [(None, T), (lambda t: t, T), (12.0, T)]),
    ("run_closed_loop", "progress", [(1, T), ("yes", T)]),
    ("tracking_metrics", "traj", [(None, T), ({}, T)]),
    ("train_offline", "plant", [(None, T), ("buck", T)]),
    ("train_offline", "reference", [(None, T), (lambda t: t, T)]),
    ("train_offline", "settings", [(None, T), ({}, T)]),
    ("train_offline", "out_dir", [(None, T), ("", V), ("  ", V), (3, T)]),
    (
        "identify",
        "u",
        [
            (None, T),
            ("abc", T),
            (np.zeros((100, 2)), V),
            (np.zeros(5), V),
            (np.r_[np.zeros(99), NAN], V),
            (np.zeros(99), V),
        ],
    ),
    ("identify", "y", [(np.full(100, INF), V), ([True] * 100, T)]),
    ("identify", "settings", [({}, T), ("fast", T)]),
    ("identify", "out_dir", [(0, T), ("", V)]),
    ("IdentifiedModel", "model", [(None, T), (nc.FuzzyController(), T)]),
]


#: the arguments for which None is a meaning (the default), not a bad value
OPTIONAL = {("run_closed_loop", "report_dt"), ("tracking_metrics", "settle_s"), ("BuckConverter", "seed"),
            ("HeatedTank", "seed"), ("Case3Settings", "jump_hold")}  # fmt: skip


def cases():
    for fn, name, values in NUMBERS:
        for v in NOT_NUMBERS:
            if not (v is None and (fn, name) in OPTIONAL):
                yield fn, name, v, T
        for v in values:
            yield fn, name, v, V
    for fn, name, values in COUNTS:
        for v in NOT_COUNTS:
            yield fn, name, v, T
        for v in values:
            yield fn, name, v, V
    for fn, name in PAIRS:
        for v, error in BAD_PAIRS:
            yield fn, name, v, error
    for fn, name, values in OTHERS:
        for v, error in values:
            yield fn, name, v, error


CASES = list(cases())


@pytest.mark.parametrize("fn,name,value,error", CASES, ids=[f"{c[0]}-{c[1]}-{i}" for i, c in enumerate(CASES)])
def test_a_bad_argument_is_refused_naming_it(fn, name, value, error, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error) as info:
        CALLS[fn](**{name: value})
    message = str(info.value)
    assert type(info.value) is error or issubclass(type(info.value), error)
    assert message.startswith(name) or f" {name}" in message or f"{name}[" in message, message
    assert not any(tmp_path.iterdir()), "it did some work before refusing"


def test_every_public_callable_is_covered():
    """Each constructor and function of `__all__` is in the table, but for the interfaces and data carriers."""
    carriers = {"ConfigError", "Controller", "Plant", "Reference", "Observation", "OfflineResult", "SimResult",
                "Trajectory", "__version__"}  # fmt: skip
    assert set(nc.__all__) - carriers == set(CALLS)
    covered = {c[0] for c in CASES}
    assert covered == set(CALLS)


# -- the defaults and the good values still work ------------------------------------------------------------------
@pytest.mark.parametrize("fn", sorted(set(CALLS) - {"train_offline", "identify"}))
def test_the_defaults_still_work(fn):
    CALLS[fn]()


def test_numpy_scalars_and_integers_are_numbers():
    plant = nc.BuckConverter(np.float64(1e-4), noise_std=np.float32(0.0), seed=np.int64(3))
    ctrl = nc.DiscretePI(1e-4, Kp=1, Ki=np.int32(100), u_bounds=np.array([-1, 1]))
    traj = nc.run_closed_loop(plant, ctrl, nc.Sine(amplitude=12, omega=30), duration=1e-3, y_bound=INF)
    assert traj.n_valid == 10 and ctrl.lo == -1.0 and isinstance(ctrl.lo, float)


def test_a_step_reference_has_metrics_over_the_whole_run():
    """The README's `tracking_metrics(traj, reference.period, ...)` with a reference without a period."""
    traj = short_traj()
    m = nc.tracking_metrics(traj, nc.Step().period, -1.0, 1.0)
    e = traj.r - traj.y
    assert m["rms_e"] == pytest.approx(float(np.sqrt(np.mean(e**2))))
    assert m["max_abs_e_after_first_period"] == pytest.approx(float(np.abs(e).max()))
    assert nc.tracking_metrics(traj) == m  # the defaults: the whole run, bounds (-1, 1)


def test_the_known_failures_are_refused():
    """The reported instances: each was accepted, ran wrong or failed with another library's message."""
    with pytest.raises(ValueError, match=r"^u_bounds must be \(lo, hi\) with lo < hi \(got \(1, -1\)\)"):
        loop(u_bounds=(1, -1))
    with pytest.raises(ValueError, match=r"^u_bounds\[0\] must be finite \(got nan\)"):
        loop(u_bounds=(NAN, 1.0))
    with pytest.raises(ValueError, match=r"^u_bounds must be"):
        nc.DiscretePI(1e-4, u_bounds=(1, -1))
    with pytest.raises(ValueError, match=r"^y_bound must be > 0 \(got -1\)"):
        loop(y_bound=-1)
    with pytest.raises(ValueError, match=r"^y_bound must be > 0 \(got nan\)"):
        loop(y_bound=NAN)
    with pytest.raises(ValueError, match=r"^duration must be > 0 and finite \(got inf\)"):
        loop(duration=INF)
    with pytest.raises(ValueError, match=r"^seed must be an integer in \[0, 4294967295\] \(got -1\)"):
        nc.OfflineSettings(seed=-1)
    with pytest.raises(TypeError, match=r"^amplitude must be a number \(got '12'\)"):
        nc.Sine(amplitude="12")
    with pytest.raises(TypeError, match=r"^Ts must be a number \(got None\)"):
        nc.BuckConverter(None)


def test_an_infinite_y_bound_never_stops_the_run():
    traj = loop(y_bound=INF)
    assert traj.stop_reason is None and traj.n_valid == 10


def test_u_bounds_saturate_as_given():
    traj = loop(controller=nc.DiscretePI(1e-4, Kp=10.0, u_bounds=(0.0, 0.25)), u_bounds=(0.0, 0.25))
    assert traj.u.min() >= 0.0 and traj.u.max() == 0.25
