"""The console scripts as a user runs them (results in a temp folder); one real process per command."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support import SMALL, cli, cli_subprocess, scalar_tags

ROOT = Path(__file__).resolve().parents[2]


def test_case1_run_writes_complete_results(tmp_path):
    run_dir = tmp_path / "run"
    p = cli_subprocess("run-online", "case=case1", "case.Ts=1e-5", "duration=0.3", f"hydra.run.dir={run_dir}",
                       cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr + p.stdout
    m = json.loads((run_dir / "metrics.json").read_text())
    for key in ("case", "scenario", "Ts", "report_dt", "duration_s", "n_steps", "sum_abs_e", "rms_e",
                "max_abs_e_after_first_period", "u_min", "u_max", "wall_s", "realtime_factor", "diverged",
                "steps_completed"):  # fmt: skip
        assert key in m, key
    assert (m["case"], m["Ts"], m["n_steps"], m["steps_completed"]) == ("case1", 1e-5, 3000, 30000)
    assert m["diverged"] is False and m["max_abs_e_after_first_period"] < 0.8
    traj = np.load(run_dir / "trajectory.npz")
    assert traj["t"][0] == pytest.approx(1e-4) and traj["t"].size == 3000
    assert m["sum_abs_e"] == pytest.approx(np.sum(np.abs(traj["r"] - traj["y"])), rel=1e-12)
    assert {"x_i_L", "x_v_C", "u", "ctrl_integral"} <= set(traj.files)
    assert (run_dir / "figures" / "response.png").stat().st_size > 10_000
    assert (run_dir / ".hydra" / "config.yaml").is_file()
    tags, acc = scalar_tags(run_dir / "tb")
    assert {"online/y", "online/r", "online/e", "online/u", "online/i_L", "ctrl/integral"} <= tags
    assert len(acc.Scalars("online/y")) == 30  # 3000 reporting samples, every 100th
    assert "figures/response" in acc.Tags()["images"]
    assert "hparam/sum_abs_e" in tags  # hparams written into this run, not a sub-run
    assert [d for d in (run_dir / "tb").iterdir() if d.is_dir()] == []
    assert "sum|e|" in p.stderr + p.stdout
    # the process ends without the interpreter's teardown (`cli._process`): the log file is flushed first
    assert "sum|e|" in (run_dir / "run_online.log").read_text().splitlines()[-1]


def test_default_run_is_case3_with_its_offline_stage(tmp_path):
    """`run-online` alone: Case 3 on the paper scenario, training the (small) offline stage into the cache."""
    run_dir, cache = tmp_path / "run", tmp_path / "cache"
    small = SMALL
    p = cli(
        "run-online", *small, "duration=0.1", f"offline.cache_dir={cache}", f"hydra.run.dir={run_dir}", cwd=tmp_path
    )
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["case"] == "case3" and m["scenario"] == "paper" and m["steps_completed"] == 1000
    assert m["controller"]["theorem4_updates"] > 0 and "sum|e|" in p.stdout + p.stderr
    assert "training" in p.stdout + p.stderr and len(list(cache.glob("*/plant_model.pt"))) == 1
    again = cli("run-online", *small, "duration=0.05", f"offline.cache_dir={cache}", f"hydra.run.dir={tmp_path / 'r2'}",
                cwd=tmp_path)  # fmt: skip
    assert again.returncode == 0 and "reusing" in again.stdout + again.stderr


@pytest.mark.slow
def test_plain_install_ships_the_configs(tmp_path):
    """`pip install .` (not editable) into a separate folder: the console script runs from any folder."""
    target = tmp_path / "site"
    pip = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), str(ROOT)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert pip.returncode == 0, pip.stderr
    assert (target / "narmax_ctrl" / "conf" / "case" / "case1.yaml").is_file()
    for c_file in ("narmax_ctrl.c", "narmax_ctrl.h", "batch_buck.c"):  # the C sources ship as package data
        assert (target / "narmax_ctrl" / "csrc" / c_file).is_file(), c_file
    env = os.environ | {"PYTHONPATH": str(target)}
    where = subprocess.run(
        [sys.executable, "-c", "import narmax_ctrl.conf as c; print(c.__file__)"],
        cwd=tmp_path, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert where.stdout.startswith(str(target)), where.stdout + where.stderr
    run_dir = tmp_path / "run"
    p = subprocess.run(
        [sys.executable, str(target / "bin" / "run-online"), "case=case1", "case.Ts=1e-5", "duration=0.01",
         "log.tensorboard=false", f"hydra.run.dir={run_dir}"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert json.loads((run_dir / "metrics.json").read_text())["n_steps"] == 100


def test_export_c_writes_a_compiling_library(tmp_path, stages):
    out = tmp_path / "c"
    stages.run("small_network")  # the cached stage it exports
    # the small budget's controller fails its structure check (export-c refuses it by default: test_outputs.py)
    p = cli_subprocess("export-c", *stages.overrides("small_network"), f"export.out_dir={out}",
                       "export.allow_unaccepted=true", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    report = json.loads((out / "export.json").read_text())
    assert (out / "narmax_ctrl.h").is_file() and (out / "narmax_ctrl.c").is_file()
    assert report["constant_bytes"] == (57 + 53) * 8  # the 5-8-1 network's and the controller's parameters
    if report["compiler"]:
        assert report["state_bytes"] > report["constant_bytes"]
