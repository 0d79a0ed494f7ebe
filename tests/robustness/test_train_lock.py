"""train-offline takes the cache lock run-online takes: started together on the same stage, one trains and the
other waits and reuses its checkpoints; a train-offline of a stage the cache holds copies them, training nothing."""

import shutil
import subprocess
import sys
from pathlib import Path

import torch
from support import SMALL

from narmax_ctrl import checkpoint

REUSED = "the cache holds this stage"


def _start(name, args, cwd):
    exe = shutil.which(name, path=str(Path(sys.executable).parent))
    return subprocess.Popen([exe, *args], cwd=cwd, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _entries(cache):
    return [d for d in cache.iterdir() if d.is_dir() and not d.name.startswith(".") and d.name != "c"]


def test_train_offline_and_run_online_started_together_train_once(tmp_path):
    cache = tmp_path / "cache"
    common = [*SMALL, f"offline.cache_dir={cache}"]
    procs = [_start("train-offline", [*common, "log.progress=false", f"hydra.run.dir={tmp_path / 'off'}"], tmp_path),
             _start("run-online", [*common, "duration=0.01", "log.tensorboard=false", "log.figures=false",
                                   f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)]  # fmt: skip
    off, run = (p.communicate(timeout=600)[0] for p in procs)
    assert [p.returncode for p in procs] == [0, 0], (off, run)
    trained = int(REUSED not in off) + int("; training" in run)
    assert trained == 1, (off, run)  # (both trained the same stage)
    assert ("reusing" in run) == (REUSED not in off)
    assert len(_entries(cache)) == 1
    assert {"plant_model.pt", "controller.pt", "metrics.json"} <= {f.name for f in (tmp_path / "off").iterdir()}


def test_a_second_train_offline_reuses_the_cached_stage(tmp_path):
    cache = tmp_path / "cache"
    common = [*SMALL, "log.progress=false", f"offline.cache_dir={cache}"]
    first = _start("train-offline", [*common, f"hydra.run.dir={tmp_path / 'a'}"], tmp_path).communicate(timeout=600)[0]
    p = _start("train-offline", [*common, f"hydra.run.dir={tmp_path / 'b'}"], tmp_path)
    second = p.communicate(timeout=600)[0]
    assert p.returncode == 0 and REUSED not in first and REUSED in second, (first, second)
    assert (tmp_path / "b" / "metrics.json").read_text() == (tmp_path / "a" / "metrics.json").read_text()
    for name in ("plant_model", "controller"):  # the same stage: the same weights
        a, b = (checkpoint.load(tmp_path / d / f"{name}.pt", name) for d in ("a", "b"))
        assert a["config_hash"] == b["config_hash"]
        assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
