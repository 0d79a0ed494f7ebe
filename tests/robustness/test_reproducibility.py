"""Same seed, same numbers; another seed, other numbers; sweep jobs do not depend on the order they ran in."""

import json
import os

from support import SMALL, SMALL_NETWORK, cli, compose

from narmax_ctrl import offline

TIMINGS = {"wall_s", "realtime_factor", "fit_s", "model_fit_s", "controller_fit_s", "estimate_s"}


def numbers(path):
    m = json.loads(path.read_text())
    out = {k: v for k, v in m.items() if k not in TIMINGS}
    if "controller_attempts" in out:  # each training's own time
        out["controller_attempts"] = [{k: v for k, v in a.items() if k not in TIMINGS}
                                      for a in out["controller_attempts"]]  # fmt: skip
    if out.get("echo_estimate"):  # the echo search's own time
        out["echo_estimate"] = {k: v for k, v in out["echo_estimate"].items() if k not in TIMINGS}
    return out


def test_train_offline_same_seed_same_metrics(tmp_path, stages):
    def train(name, *extra):
        p = cli("train-offline", *SMALL, *extra, f"offline.cache_dir={tmp_path / name / 'cache'}",
                f"hydra.run.dir={tmp_path / name}", cwd=tmp_path)  # fmt: skip
        assert p.returncode == 0, p.stdout + p.stderr
        return numbers(tmp_path / name / "metrics.json")

    a, b, c = numbers(stages.run("small") / "metrics.json"), train("b"), train("c", "seed=2")
    assert a == b
    assert a["free_run_nrmse"] != c["free_run_nrmse"] and a["config_hash"] != c["config_hash"]


def test_the_stage_does_not_depend_on_the_threads_of_the_process(tmp_path):
    """torch splits its float reductions by thread count, so the weights depend on it; the stage trains on
    `threads` whatever the process was started with (OMP_NUM_THREADS, a launcher's one thread per job)."""

    def train(name, *extra, omp="2"):  # the network's RLO: the polynomial's least squares is thread-independent
        env = os.environ | {"OMP_NUM_THREADS": omp}
        p = cli("train-offline", *SMALL, *SMALL_NETWORK, *extra, f"offline.cache_dir={tmp_path / name / 'cache'}",
                f"hydra.run.dir={tmp_path / name}", cwd=tmp_path, env=env)  # fmt: skip
        assert p.returncode == 0, p.stdout + p.stderr
        return numbers(tmp_path / name / "metrics.json")

    one, three = train("omp1", omp="1"), train("omp3", omp="3")
    assert one == three
    # what a pin to another thread count changes is too small to assert on every machine; the configuration
    # hash tells the pinned stages apart
    pinned = [
        offline.config_hash(compose("train_offline", *SMALL, *SMALL_NETWORK, f"offline.threads={n}")) for n in (2, 3)
    ]
    assert len({one["config_hash"], *pinned}) == 3


def test_sweep_jobs_do_not_depend_on_their_order(tmp_path):
    """One process runs the jobs in turn: state must not leak from one into the next."""

    def sweep(name, seeds):
        p = cli("run-online", "-m", "case=pi", f"seed={seeds}", "plant.noise_std=0.05", "duration=0.05",
                "log.tensorboard=false", f"hydra.sweep.dir={tmp_path / name}", cwd=tmp_path)  # fmt: skip
        assert p.returncode == 0, p.stdout + p.stderr
        out = {}
        for f in (tmp_path / name).glob("*/metrics.json"):
            m = numbers(f)
            out[m["seed"]] = m
        return out

    forward, backward = sweep("fwd", "0,1,2"), sweep("bwd", "2,1,0")
    assert forward == backward
    assert forward[0]["sum_abs_e"] != forward[1]["sum_abs_e"]  # the seed drives the measurement noise
