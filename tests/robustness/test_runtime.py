"""Runtime faults: divergence keeps the partial run; Ctrl-C (exit 130) and SIGTERM (exit 143) in both commands
write what they have."""

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from support import cli


def test_divergence_stops_with_step_and_cause_and_keeps_the_partial_run(tmp_path):
    run = tmp_path / "run"
    p = cli("run-online", "case=case1", "y_bound=30", "log.tensorboard=false", f"hydra.run.dir={run}", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr  # a diverging controller is a result, not an error
    m = json.loads((run / "metrics.json").read_text())
    assert m["diverged"] and m["sum_abs_e"] is None and "beyond y_bound" in m["stop_reason"]
    assert "step" in m["stop_reason"] and 0 < m["steps_completed"] < 10_000
    traj = np.load(run / "trajectory.npz")
    assert np.isfinite(traj["y"][: m["n_steps"]]).all() and np.isnan(traj["y"][m["n_steps"] :]).all()
    assert (run / "figures" / "response.png").is_file() and "diverged" in p.stdout + p.stderr


def _listen_to_ctrl_c() -> None:
    """In the child: SIGINT as a terminal's foreground process has it (a shell's background job, such as a CI
    script started with `&`, inherits it ignored, and Python then never raises KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt(args, cwd, after, wait=2.0, sig=signal.SIGINT):
    exe = shutil.which(args[0], path=str(Path(sys.executable).parent))
    p = subprocess.Popen([exe, *args[1:]], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         preexec_fn=_listen_to_ctrl_c)  # fmt: skip
    for line in p.stdout:
        if after in line:
            break
    time.sleep(wait)
    p.send_signal(sig)
    return p, p.communicate(timeout=120)[0]


def test_ctrl_c_in_run_online(tmp_path):
    run = tmp_path / "run"
    args = ["run-online", "case=case1", "case.Ts=1e-5", "duration=30", "log.tensorboard=false", f"hydra.run.dir={run}"]
    p, out = interrupt(args, tmp_path, "simulated")
    assert p.returncode == 130, out
    m = json.loads((run / "metrics.json").read_text())
    assert m["interrupted"] and m["sum_abs_e"] is None and 0 < m["steps_completed"] < 3_000_000
    assert np.load(run / "trajectory.npz")["t"].size == 300_000


def test_sigterm_in_run_online_is_ctrl_c_with_exit_143(tmp_path):
    """SIGTERM (SLURM, `timeout`): the same partial results as Ctrl-C, a log line, the shell's code 143."""
    run = tmp_path / "run"
    args = ["run-online", "case=case1", "case.Ts=1e-5", "duration=30", "log.tensorboard=false", f"hydra.run.dir={run}"]
    p, out = interrupt(args, tmp_path, "simulated", sig=signal.SIGTERM)
    assert p.returncode == 143, out
    m = json.loads((run / "metrics.json").read_text())
    assert m["interrupted"] and m["sum_abs_e"] is None and 0 < m["steps_completed"] < 3_000_000
    assert "SIGTERM" in out and np.load(run / "trajectory.npz")["t"].size == 300_000


def test_sigterm_in_validate_model(tmp_path):
    """SIGTERM while the model is simulated on a long record: a log line, exit 143, no half-written report."""
    off = tmp_path / "off"
    p = cli("train-offline", "experiment=buck_measured", "offline.model.rlo.particles=2",
            "offline.model.rlo.iterations=1", "offline.model.rlo.final_epochs=10", "log.progress=false",
            f"hydra.run.dir={off}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    n = 400_000  # about 10 s of one-step and free-run simulation after the record is loaded
    k = np.arange(n)
    record = np.c_[k * 1e-5, 2 + 0.3 * np.sign(np.sin(k * 0.01)), 14 + np.sin(k * 0.01)]
    np.savetxt(tmp_path / "long.csv", record, delimiter=",", header="sampling_time,input,y", comments="", fmt="%.8g")
    run = tmp_path / "run"
    args = [
        "validate-model",
        f"offline_dir={off}",
        f"offline.data.path={tmp_path / 'long.csv'}",
        f"hydra.run.dir={run}",
    ]
    p, out = interrupt(args, tmp_path, "loaded 1 record(s)", sig=signal.SIGTERM)
    assert p.returncode == 143, out
    assert f"terminated (SIGTERM): validate-model interrupted ({run})" in out and "Traceback" not in out, out
    assert not (run / "validation.json").exists() and not list(run.glob("figures/*.png"))


def test_sigterm_in_train_offline(tmp_path):
    run, cache = tmp_path / "run", tmp_path / "cache"
    p, out = interrupt(["train-offline", f"hydra.run.dir={run}", f"offline.cache_dir={cache}"], tmp_path, "RLO with",
                       sig=signal.SIGTERM)  # fmt: skip
    assert p.returncode == 143, out
    assert json.loads((run / "metrics.json").read_text())["interrupted"] and (run / "plant_model.pt").is_file()
    assert not list(cache.glob("*/plant_model.pt"))


def test_ctrl_c_in_train_offline(tmp_path):
    run, cache = tmp_path / "run", tmp_path / "cache"
    p, out = interrupt(["train-offline", f"hydra.run.dir={run}", f"offline.cache_dir={cache}"], tmp_path, "RLO with")
    assert p.returncode == 130, out
    m = json.loads((run / "metrics.json").read_text())
    assert m["interrupted"] and "model" in m["pso_history"]  # the iterations done so far (maybe none yet)
    assert (run / "plant_model.pt").is_file() and (run / "tb").is_dir()
    assert not list(cache.glob("*/plant_model.pt"))  # nothing half-done in the cache
    assert "nothing in the cache" in out
