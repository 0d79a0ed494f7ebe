"""A plug-in controller or reference that fails: one line naming it, the steps done kept (a controller mid-run),
nothing started (a reference), and the next run in the same folder works."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from support import cli

PLUGIN = textwrap.dedent("""
    import math
    import numpy as np
    from narmax_ctrl import Controller, Reference

    class Faulty(Controller):
        signal_names = ()

        def __init__(self, Ts, mode="raise", at=5):
            super().__init__(Ts)
            self.mode, self.at, self.k = mode, at, 0

        def reset(self):
            self.k = 0

        def step(self, obs):
            self.k += 1
            if self.k > self.at:
                if self.mode == "raise":
                    raise ZeroDivisionError("boom")
                return {"none": None, "str": "0.5", "array": np.zeros(2), "complex": 1j}[self.mode]
            return 0.3

        def signals(self):
            return ()

    class BadReference(Reference):
        def __init__(self, mode="raise"):
            self.mode = mode

        @property
        def period(self):
            return None

        def __call__(self, t):
            t = np.asarray(t, float)
            if self.mode == "raise":
                raise KeyError("table")
            if self.mode == "shape":
                return np.zeros(3)
            return np.where(t > 0.001, np.nan, 1.0)
""")


@pytest.fixture
def plugin_dir(tmp_path):
    """A user's folder: the module, a case naming the controller, a scenario naming the reference."""
    (tmp_path / "faulty_parts.py").write_text(PLUGIN)
    (tmp_path / "conf" / "case").mkdir(parents=True)
    (tmp_path / "conf" / "scenario").mkdir()
    (tmp_path / "conf" / "case" / "faulty.yaml").write_text(
        "_target_: faulty_parts.Faulty\nname: faulty\nmode: raise\nat: 5\n"
    )
    for mode in ("raise", "shape", "nan"):
        (tmp_path / "conf" / "scenario" / f"bad_{mode}.yaml").write_text(
            f"name: bad_{mode}\nreference:\n  _target_: faulty_parts.BadReference\n  mode: {mode}\n"
        )
    return tmp_path


def run(folder, *args):
    return cli("run-online", "duration=0.01", "log.tensorboard=false", f"hydra.run.dir={folder / 'run'}",
               f"hydra.searchpath=[file://{folder / 'conf'}]", *args, cwd=folder, pythonpath=(folder,))  # fmt: skip


@pytest.mark.parametrize("mode", ["raise", "none", "str", "array", "complex"])
@pytest.mark.parametrize("at", [0, 20])
def test_a_plugin_controller_that_fails_keeps_the_steps_done(plugin_dir, mode, at):
    r = run(plugin_dir, "case=faulty", f"case.mode={mode}", f"case.at={at}")
    out = r.stdout + r.stderr
    assert r.returncode == 3, out
    assert "Traceback" not in out and "controller Faulty.step" in out
    run_dir = plugin_dir / "run"
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["controller_failed"] and not m["plant_failed"] and m["sum_abs_e"] is None
    assert m["steps_completed"] == at and f"at step {at}" in m["stop_reason"]
    traj = np.load(run_dir / "trajectory.npz")
    assert np.isfinite(traj["y"][:at]).all() and np.isnan(traj["y"][at + 1 :]).all()
    ok = run(plugin_dir, "case=pi")
    assert ok.returncode == 0, ok.stdout + ok.stderr


@pytest.mark.parametrize("mode", ["raise", "shape", "nan"])
def test_a_plugin_reference_that_fails_is_one_line_before_the_run(plugin_dir, mode):
    r = run(plugin_dir, "case=pi", f"scenario=bad_{mode}")
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    assert "Traceback" not in out and "reference BadReference(t)" in out
    assert not (plugin_dir / "run" / "metrics.json").exists()
