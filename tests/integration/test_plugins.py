"""Plug-ins: a user's plant, reference and controller, in the user's module and config folder, through the CLI."""

import json
import os
import textwrap
from pathlib import Path

import pytest
from support import SMALL, cli

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "plugin"


def env_with(path: Path) -> dict:
    return os.environ | {"PYTHONPATH": os.pathsep.join([str(path), os.environ.get("PYTHONPATH", "")])}


#: a plant written for this test only (never in the repository): a first-order lag with a static gain
USER_PLANT = textwrap.dedent("""
    import math
    from narmax_ctrl import Plant

    class Lag(Plant):
        def __init__(self, Ts, *, gain=2.0, tau=0.05, seed=None):
            super().__init__(Ts)
            if not tau > 0:
                raise ValueError(f"tau must be > 0 (got {tau})")
            self.gain, self.a, self.seed = gain, math.exp(-Ts / tau), seed
            self.reset()

        def reset(self):
            self.x, self._t = 0.0, 0.0
            return 0.0

        def step(self, u):
            self.x = self.a * self.x + (1 - self.a) * self.gain * u * (1 + 0.3 * u)  # a mild static nonlinearity
            self._t += self.Ts
            return self.x

        @property
        def t(self):
            return self._t

        @property
        def state(self):
            return (self.x,)
""")


def user_folder(tmp_path: Path, plant_yaml: str = "") -> Path:
    (tmp_path / "user_plant.py").write_text(USER_PLANT)
    conf = tmp_path / "conf"
    (conf / "plant").mkdir(parents=True)
    (conf / "scenario").mkdir()
    (conf / "plant" / "lag.yaml").write_text(plant_yaml or "_target_: user_plant.Lag\nTs: 1.0e-3\ngain: 2.0\n")
    (conf / "scenario" / "lag_sine.yaml").write_text(
        textwrap.dedent("""
        defaults:
          - base_scenario
          - /reference/base_reference@reference
          - _self_
        name: lag_sine
        u_min: 0.0
        u_max: 1.0
        duration: 1.0
        report_dt: 1.0e-3
        reference: {kind: sine, amplitude: 0.6, omega: 12.0, offset: 1.2}
    """)
    )
    return conf


@pytest.mark.slow
def test_a_plant_outside_the_repository_runs_train_offline_and_case3(tmp_path):
    """No steady-state inverse, no scales, no preset: the pipeline derives what it needs from the plant (in its
    own process, the plug-in on PYTHONPATH; the small budget: the pipeline, not the controller's quality)."""
    conf = user_folder(tmp_path)
    common = ["plant=lag", "scenario=lag_sine", f"hydra.searchpath=[file://{conf}]",
              f"offline.cache_dir={tmp_path / 'cache'}", *SMALL]  # fmt: skip
    p = cli("train-offline", *common, f"hydra.run.dir={tmp_path / 'off'}", cwd=tmp_path, env=env_with(tmp_path))
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((tmp_path / "off" / "metrics.json").read_text())
    assert m["scalers"]["S_y"] == pytest.approx(1 / (2 * 1.8)) and m["scalers"]["S_u"] == pytest.approx(1.0)
    assert m["free_run_nrmse"] < 0.2
    assert "time scale of Lag from a step probe" in p.stdout + p.stderr
    p = cli("run-online", *common, f"hydra.run.dir={tmp_path / 'on'}", cwd=tmp_path, env=env_with(tmp_path))
    assert p.returncode == 0, p.stdout + p.stderr
    on = json.loads((tmp_path / "on" / "metrics.json").read_text())
    assert on["plant"] == "lag" and on["case"] == "case3" and not on["diverged"] and on["n_steps"] == 1000
    assert "reusing" in p.stdout + p.stderr  # the stage train-offline cached


@pytest.mark.parametrize(
    "plant_yaml,message",
    [("_target_: no_such_module.Lag\nTs: 1.0e-3\n", "plant._target_: cannot import 'no_such_module.Lag'"),
     ("_target_: user_plant.Lag\nTs: 1.0e-3\ngian: 2.0\n", "plant.gian: Lag takes no such argument"),
     ("_target_: user_plant.Lag\nTs: 1.0e-3\ntau: -1.0\n", "plant.tau must be > 0"),
     ("_target_: user_plant.Lag\ngain: 2.0\n", "plant.Ts must be given in a plug-in plant's YAML"),
     ("_target_: math.sqrt\nTs: 1.0e-3\n", "plant._target_"),
     ("_target_: collections.OrderedDict\nTs: 1.0e-3\n", "is not a narmax_ctrl.plants.base.Plant")],
)  # fmt: skip
def test_plug_in_mistakes_are_one_line(tmp_path, plant_yaml, message):
    conf = user_folder(tmp_path, plant_yaml)
    p = cli("run-online", "plant=lag", "scenario=lag_sine", "case=pi", f"hydra.searchpath=[file://{conf}]",
            f"hydra.run.dir={tmp_path / 'on'}", cwd=tmp_path, pythonpath=(tmp_path,))  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert message in out and "Traceback" not in out


@pytest.mark.slow
def test_the_shipped_example_plant_reference_and_controller(tmp_path):
    """examples/plugin: its controller (which asks for the plant) and Case 3 on its motor and reference."""
    common = ["plant=dc_motor", "scenario=motor_square", f"hydra.searchpath=[file://{EXAMPLE / 'conf'}]", *SMALL,
              f"offline.cache_dir={tmp_path / 'cache'}", "duration=3.2"]  # fmt: skip
    runs = {}
    for case in ("feedforward_p", "case3"):
        run = tmp_path / case
        p = cli("run-online", *common, f"case={case}", f"hydra.run.dir={run}", cwd=tmp_path, env=env_with(EXAMPLE))
        assert p.returncode == 0, p.stdout + p.stderr
        runs[case] = json.loads((run / "metrics.json").read_text())
        assert runs[case]["plant"] == "dc_motor" and not runs[case]["diverged"]
    assert runs["feedforward_p"]["case"] == "feedforward_p"
    # the feed-forward knows the motor exactly: the tracking error is a fraction of the 40 rad/s swing
    assert runs["feedforward_p"]["max_abs_e_after_first_period"] < 20.0


@pytest.mark.study  # about 20 s: the motor's offline stage at the default budget
def test_the_motor_plug_in_gets_an_accepted_inverse_and_case3_tracks_it(tmp_path):
    """examples/plugin's DC motor (5 ms against a 0.65 s time scale: a one-step inverse needs a steep gain):
    the default stage's controller passes its structure check with `b0 du/dy` near 1, and after the first
    reference period Case 3 tracks within a small fraction of the PI's error (docs/interpretation.md,
    "Scaled data vectors": 0.00067 rad/s rms against 10.9 for `case=pi`)."""
    common = ["plant=dc_motor", "scenario=motor_square", f"hydra.searchpath=[file://{EXAMPLE / 'conf'}]",
              f"offline.cache_dir={tmp_path / 'cache'}"]  # fmt: skip
    p = cli("train-offline", *common, f"hydra.run.dir={tmp_path / 'off'}", cwd=tmp_path, env=env_with(EXAMPLE))
    assert p.returncode == 0, p.stdout + p.stderr
    check = json.loads((tmp_path / "off" / "metrics.json").read_text())["controller_structure"]
    assert check["accepted"] and 0.7 <= check["inverse_gain_ratio"] <= 1.3, check
    runs = {}
    for case in ("case3", "pi"):
        p = cli("run-online", *common, f"case={case}", f"hydra.run.dir={tmp_path / case}", cwd=tmp_path,
                env=env_with(EXAMPLE))  # fmt: skip
        assert p.returncode == 0, p.stdout + p.stderr
        runs[case] = json.loads((tmp_path / case / "metrics.json").read_text())
    assert runs["case3"]["rms_e"] < 0.005 and runs["case3"]["rms_e"] < 1e-3 * runs["pi"]["rms_e"], runs
    assert runs["case3"]["sum_abs_e"] < runs["pi"]["sum_abs_e"]
