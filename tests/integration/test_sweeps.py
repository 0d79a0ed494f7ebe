"""Sweeps through Hydra's launchers: the basic one, joblib (parallel jobs), submitit's local executor."""

import json

import pytest
from support import cli

from narmax_ctrl.report import main as compare


@pytest.mark.parametrize(
    "launcher", [[], ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], ["hydra/launcher=submitit_local"]],
    ids=["basic", "joblib", "submitit_local"],
)  # fmt: skip
def test_two_job_sweep(tmp_path, launcher):
    sweep = tmp_path / "sweep"
    p = cli("run-online", "-m", "case=pi", "case.Kp=0.02,0.03", "duration=0.3", *launcher, f"hydra.sweep.dir={sweep}",
            cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    metrics = sorted((json.loads(f.read_text()) for f in sweep.glob("*/metrics.json")), key=lambda m: m["sum_abs_e"])
    assert len(metrics) == 2 and metrics[0]["sum_abs_e"] != metrics[1]["sum_abs_e"]
    # the summary table matches the jobs' metrics, and there is one plot per metric against the swept key
    assert compare([str(sweep), "--out", str(tmp_path / "report")]) == 0
    rows = (tmp_path / "report" / "comparison.csv").read_text().splitlines()[1:]
    assert sorted(float(r.split(",")[6]) for r in rows) == [m["sum_abs_e"] for m in metrics]
    assert (tmp_path / "report" / "sweep_case.Kp.png").is_file()
    # hparams live in each job's own folder (one HParams session per job, no timestamped sub-run)
    for job in sweep.glob("[0-9]"):
        assert not [d for d in (job / "tb").iterdir() if d.is_dir()]


@pytest.mark.parametrize(
    "launcher", [[], ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]], ids=["basic", "joblib"]
)
def test_a_refused_job_does_not_stop_the_sweep(tmp_path, launcher):
    """Every job that can run runs; the refused one is named at the end, leaves no results, and the exit is 2."""
    sweep = tmp_path / "sweep"
    p = cli("run-online", "-m", "case=pi", "plant.Ts=1e-4,-1,2e-4", "duration=0.05", "log.tensorboard=false",
            *launcher, f"hydra.sweep.dir={sweep}", cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "1 job(s) of the sweep were refused" in out and "Traceback" not in out, out
    assert sorted(f.parent.name for f in sweep.glob("*/metrics.json")) == ["0", "2"]
    assert "plant.Ts must be > 0" in (sweep / "1" / "refused.txt").read_text()
    assert not (sweep / "1" / "trajectory.npz").exists()
