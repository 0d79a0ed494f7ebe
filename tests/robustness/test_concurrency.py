"""Two runs that need the same offline stage at once: one trains, the other waits and reuses it."""

import shutil
import subprocess
import sys
from pathlib import Path

from support import SMALL


def test_two_processes_share_one_training(tmp_path):
    cache = tmp_path / "cache"
    exe = shutil.which("run-online", path=str(Path(sys.executable).parent))
    common = [*SMALL, "duration=0.01", "log.tensorboard=false", f"offline.cache_dir={cache}"]
    procs = [subprocess.Popen([exe, *common, f"hydra.run.dir={tmp_path / name}"], cwd=tmp_path, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT) for name in ("a", "b")]  # fmt: skip
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert sum("; training" in o for o in outs) == 1 and sum("reusing" in o for o in outs) == 1
    # the stage entries (c/ beside them holds the compiled C steps of online.backend)
    entries = [d for d in cache.iterdir() if d.is_dir() and not d.name.startswith(".") and d.name != "c"]
    assert len(entries) == 1 and {f.name for f in entries[0].iterdir()} == {"plant_model.pt", "controller.pt",
                                                                             "metrics.json"}  # fmt: skip
    assert not [d for d in cache.iterdir() if d.is_dir() and d.name.startswith(".")]  # no half-written folder
