"""A user's plant that fails at run time: one line naming the class and method, no traceback, the steps before
the fault kept (run-online: exit 3, metrics and trajectory up to it; train-offline: exit 2, nothing cached), and
the next normal run in the same folder works."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from support import SMALL, cli

#: a first-order lag that fails as `fault` says, from its `at`-th step after a reset on (never written to the
#: repository); `trigger`: a file that must exist for the fault to fire (empty: always)
FAULTY = textwrap.dedent("""
    import math
    import os
    import numpy as np
    from narmax_ctrl import Plant
    from narmax_ctrl.plants import SimResult

    BAD_OUTPUT = {"step_nan": float("nan"), "step_inf": float("inf"), "step_none": None, "step_str": "1.0",
                  "step_array": np.array([1.0, 2.0]), "step_complex": 1.0 + 2.0j}
    BAD_STATE = {"state_none": None, "state_length": (1.0, 2.0), "state_nan": (float("nan"),), "state_str": ("x",)}

    class Faulty(Plant):
        state_names = ("x",)

        def __init__(self, Ts, *, fault="none", at=1, trigger="", seed=None):
            super().__init__(Ts)
            self.fault, self.at, self.trigger = fault, at, trigger
            self.a = math.exp(-Ts / 0.05)
            self.x, self.n = 0.0, 0

        def firing(self, prefix):
            armed = not self.trigger or os.path.exists(self.trigger)
            return armed and self.fault.startswith(prefix) and self.n >= self.at

        def reset(self):
            self.x, self.n = 0.0, 0
            if self.fault == "reset_raises" and (not self.trigger or os.path.exists(self.trigger)):
                raise RuntimeError("no reset")
            return None if self.fault == "reset_none" else 0.0

        def step(self, u):
            self.n += 1
            self.x = self.a * self.x + (1 - self.a) * 2.0 * u
            if self.firing("step_raises"):
                raise ValueError("boom")
            if self.firing("flat"):
                return 0.0
            return BAD_OUTPUT[self.fault] if self.firing("step_") else self.x

        def steady_input(self, y):
            if self.fault == "steady_raises":
                return 1 / 0  # a plug-in's own bug
            if self.fault == "steady_shape":
                return np.zeros(3)
            raise NotImplementedError

        @property
        def t(self):
            return self.n * self.Ts

        @property
        def state(self):
            if self.firing("state_raises"):
                raise KeyError("x")
            return BAD_STATE[self.fault] if self.firing("state_") else (self.x,)

    class OwnSimulate(Faulty):
        def simulate(self, u_sequence, reset=True):
            res = super().simulate(u_sequence, reset)
            if self.fault == "simulate_short":
                return SimResult(t=res.t[:-1], u=res.u[:-1], y=res.y[:-1], x=res.x[:-1])
            return res
""")
#: a scenario as a user writes it: no defaults list, a built-in reference by its kind
SCENARIO = textwrap.dedent("""
    name: mine
    u_min: 0.0
    u_max: 1.0
    duration: 0.1
    report_dt: 1.0e-3
    reference: {kind: sine, amplitude: 0.6, omega: 12.0, offset: 1.2}
""")
N_STEPS = 100  # duration / report_dt
#: the excitation's durations in seconds: train-offline skips the step probe
NO_PROBE = ["offline.excitation.block_s=0.4", "offline.excitation.slow_hold_min_s=0.04",
            "offline.excitation.slow_hold_max_s=0.16", "offline.excitation.lp_tau_s=0.008"]  # fmt: skip


def user_folder(tmp_path: Path) -> Path:
    (tmp_path / "faulty.py").write_text(FAULTY)
    conf = tmp_path / "conf"
    (conf / "plant").mkdir(parents=True, exist_ok=True)
    (conf / "scenario").mkdir(exist_ok=True)
    for name, cls in (("faulty", "Faulty"), ("own_simulate", "OwnSimulate")):
        (conf / "plant" / f"{name}.yaml").write_text(f"_target_: faulty.{cls}\nTs: 1.0e-3\nfault: none\nat: 1\n"
                                                     "trigger: ''\n")  # fmt: skip
    (conf / "scenario" / "mine.yaml").write_text(SCENARIO)
    return conf


def run(tmp_path: Path, command: str, *args: str, plant: str = "faulty"):
    conf = user_folder(tmp_path)
    return cli(command, f"plant={plant}", "scenario=mine", f"hydra.searchpath=[file://{conf}]", *args, cwd=tmp_path,
               pythonpath=(tmp_path,))  # fmt: skip


def assert_one_line(p, words: str) -> str:
    """Exactly one line of the output names the fault, and there is no traceback; returns that line."""
    out = p.stdout + p.stderr
    assert "Traceback" not in out, out
    lines = [ln for ln in out.splitlines() if words in ln]
    assert len(lines) == 1, out
    return lines[0]


#: (fault, the step it fires at, the words of its line); the samples kept are the steps before it
ONLINE = [
    ("step_raises", 1, "plant Faulty.step raised ValueError: boom (faulty.py:"),
    ("step_raises", 40, "plant Faulty.step raised ValueError: boom (faulty.py:"),
    ("step_nan", 1, "plant Faulty.step returned a non-finite output y = nan"),
    ("step_inf", 57, "plant Faulty.step returned a non-finite output y = inf"),
    ("step_none", 40, "plant Faulty.step returned None, not one real number"),
    ("step_str", 1, "plant Faulty.step returned '1.0', not one real number"),
    ("step_array", 40, "plant Faulty.step returned an array of shape (2,), not one real number"),
    ("step_complex", 99, "plant Faulty.step returned (1+2j), not one real number"),
    ("state_raises", 1, "plant Faulty.state raised KeyError: 'x'"),
    ("state_none", 40, "plant Faulty.state returned None, not a sequence of numbers"),
    ("state_length", 40, "plant Faulty.state returned 2 values where its state_names ('x',) gave 1"),
    ("state_nan", 1, "plant Faulty.state returned (nan,), not finite numbers"),
    ("state_str", 40, "plant Faulty.state returned ('x',), not finite numbers"),
    ("reset_raises", None, "plant Faulty.reset raised RuntimeError: no reset"),
    ("reset_none", None, "plant Faulty.reset returned None, not one real number"),
]


def check_partial(run_dir: Path, kept: int, words: str) -> None:
    """metrics.json and trajectory.npz hold the `kept` samples before the fault and the fault's stop_reason."""
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["plant_failed"] and not m["diverged"] and not m["interrupted"], m
    assert words in m["stop_reason"] and f"at step {kept} " in m["stop_reason"], m["stop_reason"]
    assert m["n_steps"] == kept and m["steps_completed"] == kept and m["sum_abs_e"] is None
    traj = np.load(run_dir / "trajectory.npz")
    assert traj["t"].size == N_STEPS
    assert np.isfinite(traj["y"][:kept]).all() and np.isnan(traj["y"][kept:]).all()
    assert np.isfinite(traj["x_x"][:kept]).all()


def check_normal_run(tmp_path: Path, run_dir: Path, *args: str) -> None:
    """The run without the fault, in the same folder, as if the folder were new."""
    p = run(tmp_path, "run-online", *args, f"hydra.run.dir={run_dir}")
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((run_dir / "metrics.json").read_text())
    assert not m["plant_failed"] and m["stop_reason"] is None and m["n_steps"] == N_STEPS
    assert np.isfinite(np.load(run_dir / "trajectory.npz")["y"]).all()


@pytest.mark.parametrize("fault,at,words", ONLINE, ids=[f"{f}-{a}" for f, a, _ in ONLINE])
def test_run_online_keeps_the_steps_before_a_plant_fault(tmp_path, fault, at, words):
    run_dir = tmp_path / "run"
    common = ["case=pi", "log.tensorboard=false"]
    p = run(tmp_path, "run-online", *common, f"plant.fault={fault}", f"plant.at={at or 1}",
            f"hydra.run.dir={run_dir}")  # fmt: skip
    assert p.returncode == 3, p.stdout + p.stderr
    kept = 0 if at is None else at - 1
    line = assert_one_line(p, words)
    assert f"the {kept} samples before it are in" in line
    check_partial(run_dir, kept, words)
    assert (run_dir / "figures" / "response.png").is_file()
    check_normal_run(tmp_path, run_dir, *common)


@pytest.mark.parametrize("case", ["case2", "pi"])
@pytest.mark.parametrize("fault,at,words", [ONLINE[0], ONLINE[4], ONLINE[10]], ids=["raises-1", "none-40", "state-40"])
def test_every_case_stops_the_same_way(tmp_path, case, fault, at, words):
    """The loop is the boundary: the controller does not matter (TensorBoard written for the partial run too)."""
    run_dir = tmp_path / "run"
    p = run(tmp_path, "run-online", f"case={case}", f"plant.fault={fault}", f"plant.at={at}",
            f"hydra.run.dir={run_dir}")  # fmt: skip
    assert p.returncode == 3, p.stdout + p.stderr
    assert_one_line(p, words)
    check_partial(run_dir, at - 1, words)
    assert any((run_dir / "tb").iterdir())
    check_normal_run(tmp_path, run_dir, f"case={case}")


#: (plant, fault, step, overrides, words): where the offline stage drives the plant
OFFLINE = [
    ("faulty", "step_raises", 1, [], "plant Faulty.step raised ValueError: boom (faulty.py:"),
    ("faulty", "step_nan", 7000, [], "plant Faulty.step returned a non-finite output y = nan"),
    ("faulty", "state_raises", 1, [], "plant Faulty.state raised KeyError: 'x'"),
    ("faulty", "reset_raises", 1, [], "plant Faulty.reset raised RuntimeError: no reset"),
    ("faulty", "flat", 1, [], "plant Faulty: the step probe from u = 0.25 to 0.75 gave a constant output"),
    ("faulty", "step_none", 1, NO_PROBE, "plant Faulty.step returned None, not one real number"),
    ("faulty", "step_array", 3000, NO_PROBE, "plant Faulty.step returned an array of shape (2,)"),
    ("own_simulate", "simulate_short", 1, NO_PROBE, "plant OwnSimulate.simulate returned outputs of shape (5999,) "
     "for 6000 inputs"),
    ("own_simulate", "step_raises", 1, NO_PROBE, "plant OwnSimulate.step raised ValueError: boom"),
]  # fmt: skip


@pytest.mark.parametrize("plant,fault,at,overrides,words", OFFLINE, ids=[f"{p}-{f}-{a}" for p, f, a, *_ in OFFLINE])
def test_train_offline_refuses_a_plant_fault_in_one_line(tmp_path, plant, fault, at, overrides, words):
    cache = tmp_path / "cache"
    p = run(tmp_path, "train-offline", *SMALL, *overrides, f"plant.fault={fault}", f"plant.at={at}",
            f"offline.cache_dir={cache}", f"hydra.run.dir={tmp_path / 'off'}", plant=plant)  # fmt: skip
    assert p.returncode == 2, p.stdout + p.stderr
    line = assert_one_line(p, words)
    assert ("under the offline stage's excitation" if overrides else "step probe") in line
    assert not cache.exists() or not [e for e in cache.iterdir() if e.is_dir()]  # no entry, whole or partial
    assert not (tmp_path / "off" / "metrics.json").exists() and not list((tmp_path / "off").glob("*.pt"))


@pytest.mark.slow
def test_case3_after_a_refused_stage_trains_and_keeps_a_faulty_runs_steps(tmp_path):
    """train-offline refused on the fault, then trained in the same folder; Case 3 from that cache with the fault
    armed mid-run (exit 3, the steps before it kept), then the same run without it in the same folder."""
    trigger = tmp_path / "armed"
    stage = [*SMALL, f"offline.cache_dir={tmp_path / 'cache'}", "plant.fault=step_raises", "plant.at=40",
             f"plant.trigger={trigger}"]  # fmt: skip
    off = tmp_path / "off"
    trigger.touch()
    p = run(tmp_path, "train-offline", *stage, f"hydra.run.dir={off}")
    assert p.returncode == 2, p.stdout + p.stderr
    assert_one_line(p, "plant Faulty.step raised ValueError: boom")
    trigger.unlink()
    p = run(tmp_path, "train-offline", *stage, f"hydra.run.dir={off}")
    assert p.returncode == 0, p.stdout + p.stderr
    run_dir = tmp_path / "run"
    trigger.touch()
    online = [*stage, "case=case3", "online.backend=python", "log.tensorboard=false"]
    p = run(tmp_path, "run-online", *online, f"hydra.run.dir={run_dir}")
    assert p.returncode == 3, p.stdout + p.stderr
    assert "reusing" in p.stdout + p.stderr
    assert_one_line(p, "plant Faulty.step raised ValueError: boom")
    check_partial(run_dir, 39, "plant Faulty.step raised ValueError: boom")
    trigger.unlink()
    check_normal_run(tmp_path, run_dir, *online)


@pytest.mark.parametrize("command", ["run-online", "train-offline"])
@pytest.mark.parametrize(
    "fault,words",
    [("steady_raises", "plant Faulty.steady_input raised ZeroDivisionError: division by zero (faulty.py:"),
     ("steady_shape", "plant Faulty.steady_input returned shape (3,) for outputs of shape")],
)  # fmt: skip
def test_a_faulty_steady_input_is_refused_before_any_work(tmp_path, command, fault, words):
    run_dir = tmp_path / "run"
    args = ["case=pi"] if command == "run-online" else [*SMALL, f"offline.cache_dir={tmp_path / 'cache'}"]
    p = run(tmp_path, command, *args, f"plant.fault={fault}", f"hydra.run.dir={run_dir}")
    assert p.returncode == 2, p.stdout + p.stderr
    assert_one_line(p, words)
    cache = tmp_path / "cache"
    assert not (run_dir / "metrics.json").exists()
    assert not cache.exists() or not [e for e in cache.iterdir() if e.is_dir()]  # no entry (a lock file may stay)
