"""Case 1 on the paper scenario, 1 s, against the figures of an independent simulation (DESIGN section 5)."""

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl.experiment import run_online


def run(tmp_path, *overrides):
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("run_online", overrides=["case=case1", "log.tensorboard=false", *overrides]))
    return run_online(cfg, tmp_path)


@pytest.mark.study
def test_case1_tracks_when_sampled_fast(tmp_path):
    """At 1e-5 the printed gains track 12 sin 30t: sum|e| about 4,700 over 1 s, max |e| about 0.76 V."""
    m = run(tmp_path, "case.Ts=1e-5")
    assert not m["diverged"] and m["n_steps"] == 10_000
    assert m["sum_abs_e"] == pytest.approx(4700, rel=0.05)
    assert m["max_abs_e_after_first_period"] == pytest.approx(0.76, abs=0.03)
    assert m["rms_e"] == pytest.approx(0.5, abs=0.05)
    assert m["u_saturated_fraction"] == 0.0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["sum_abs_e"] == m["sum_abs_e"]


@pytest.mark.study
def test_case1_as_printed_limit_cycles_at_paper_period(tmp_path):
    """At 1e-4 the sampled loop is unstable; the clip to [-1, 1] holds it in a limit cycle."""
    m = run(tmp_path, "case.Ts=1e-4")
    assert m["u_saturated_fraction"] > 0.5
    assert m["max_abs_e_after_first_period"] > 10.0
    assert m["sum_abs_e"] is None or m["sum_abs_e"] > 20 * 4700
    traj = np.load(tmp_path / "trajectory.npz")
    late = traj["u"][traj["t"] > 0.5]
    assert np.mean(np.abs(late) == 1.0) > 0.9  # bang-bang between the bounds


@pytest.mark.study
def test_physical_scenario_case1_fast(tmp_path):
    """Physical scenario (u in [0, 1], 12 + 4 sin 30t): Case 1 at 1e-5 about 1,840 over 1 s."""
    m = run(tmp_path, "case.Ts=1e-5", "scenario=physical")
    assert m["sum_abs_e"] == pytest.approx(1840, rel=0.05)
    assert m["u_min"] >= 0.0 and m["u_max"] <= 1.0
