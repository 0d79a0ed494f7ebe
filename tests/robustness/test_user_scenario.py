"""A user's scenario file as written by hand (no defaults list): a built-in reference by its `kind`, and its
mistakes as one line."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from support import cli


def scenario(tmp_path: Path, reference: str) -> Path:
    conf = tmp_path / "conf"
    (conf / "scenario").mkdir(parents=True, exist_ok=True)
    (conf / "scenario" / "mine.yaml").write_text(
        textwrap.dedent(f"""
        name: mine
        u_min: 0.0
        u_max: 1.0
        reference: {reference}
    """)
    )
    return conf


def run(tmp_path: Path, reference: str):
    conf = scenario(tmp_path, reference)
    return cli("run-online", "scenario=mine", "case=pi", "duration=0.05", "log.tensorboard=false", "log.figures=false",
               f"hydra.searchpath=[file://{conf}]", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip


@pytest.mark.parametrize(
    "reference,expected",
    [("{kind: sine, amplitude: 2, omega: 10, offset: 12}", lambda t: 12 + 2 * np.sin(10 * t)),
     ("{kind: step, step_initial: 8, step_final: 14, step_time: 0.02}", lambda t: np.where(t >= 0.02, 14.0, 8.0)),
     ("{amplitude: 3.0, offset: 10.0}", lambda t: 10 + 3 * np.sin(30 * t))],  # kind: sine and omega by default
)  # fmt: skip
def test_a_built_in_reference_needs_no_defaults_list(tmp_path, reference, expected):
    p = run(tmp_path, reference)
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["scenario"] == "mine" and m["n_steps"] == 500
    traj = np.load(tmp_path / "run" / "trajectory.npz")
    np.testing.assert_allclose(traj["r"], expected(traj["t"]), atol=1e-12)


@pytest.mark.parametrize(
    "reference,words",
    [("{kind: sine, amplitud: 2}", "scenario.reference.amplitud: a built-in reference has no such key"),
     ("{kind: sine, amplitude: abc}", "scenario.reference.amplitude: Value 'abc' of type 'str' could not be"),
     ("{kind: ramp}", "scenario.reference.kind must be one of"),
     ("{kind: sine, omega: -1}", "scenario.reference.omega must be > 0"),
     ("5", "scenario.reference must be a mapping"),
     ("[1, 2]", "scenario.reference must be a mapping"),
     ("{_target_: no_such.Ref}", "scenario.reference._target_: cannot import 'no_such.Ref'")],
)  # fmt: skip
def test_a_mistake_in_the_reference_is_one_line(tmp_path, reference, words):
    p = run(tmp_path, reference)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "Traceback" not in out, out
    assert len([ln for ln in out.splitlines() if words in ln]) == 1, out
    assert not (tmp_path / "run" / "metrics.json").exists()
