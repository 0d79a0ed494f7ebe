"""The console scripts as the tests call them: in this process by default, in a real one where it matters.

`cli(name, *args, cwd=...)` runs the entry point of `pyproject.toml`'s `[project.scripts]` in-process with
`sys.argv`, the working folder, stdout and stderr, the logging set-up and the signal handlers of its own,
and returns a `subprocess.CompletedProcess` with what a shell would see: the exit code (2 for a refusal,
1 and a traceback for an uncaught exception) and the captured output. A run that needs its own process
(an `env`, a signal, concurrency, the installed script itself) goes through `cli_subprocess`.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import shutil
import signal
import subprocess
import sys
import traceback
from importlib.metadata import entry_points
from pathlib import Path

#: the default (polynomial) offline stage on a small budget: seconds to train, a controller that may fail its check
SMALL = [
    "offline.excitation.n_samples=6000",
    "offline.controller.rlo.particles=4", "offline.controller.rlo.iterations=2",
    "offline.controller.rlo.final_epochs=60", "offline.controller.retries=0",
]  # fmt: skip
#: with SMALL: the 5-8-1 network plant model (`offline.model.kind=network`) on a small RLO budget
SMALL_NETWORK = [
    "offline.model.kind=network",
    "offline.model.rlo.particles=4",
    "offline.model.rlo.iterations=2",
    "offline.model.rlo.final_epochs=60",
]
#: the heated tank (`experiment=tank`) on a small budget: its controller fails the structure check
TANK_SMALL = ["experiment=tank", "offline.excitation.n_samples=3000", "offline.controller.rlo.particles=4",
              "offline.controller.rlo.iterations=2", "offline.controller.rlo.epochs=1",
              "offline.controller.rlo.final_epochs=60"]  # fmt: skip


def compose(config_name: str, *overrides: str):
    """The typed configuration `config_name` with `overrides`, as the console script would build it."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas

    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        return OmegaConf.to_object(hydra_compose(config_name, overrides=list(overrides)))


def scalar_tags(tb_dir: Path) -> tuple[set[str], object]:
    """The scalar tags of a TensorBoard folder, and its accumulator (for the values and image tags)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb_dir), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    acc.Reload()
    return set(acc.Tags()["scalars"]), acc


def _entry(name: str):
    (ep,) = [ep for ep in entry_points(group="console_scripts") if ep.name == name]
    script = ep.load()
    return getattr(script, "__wrapped__", script)  # in-process: the entry point, without the process's own exit


def cli_subprocess(name: str, *args: str, cwd: Path, env: dict | None = None, timeout: float = 600):
    """The installed console script `name` in a new process."""
    exe = shutil.which(name, path=str(Path(sys.executable).parent)) or name
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def cli(name: str, *args: str, cwd: Path, env: dict | None = None, pythonpath: tuple[Path, ...] = ()
        ) -> subprocess.CompletedProcess:  # fmt: skip
    """The console script `name` with `args` run from `cwd`; in-process unless an environment is given.

    `pythonpath`: folders put first on `sys.path` for this run (a user's plug-in modules), and the modules
    imported from them forgotten afterwards."""
    if env is not None:  # a process environment (thread variables, a sitecustomize) needs a process
        return cli_subprocess(name, *args, cwd=cwd, env=env)
    from narmax_ctrl.cli import exit_status  # the status the generated script's `sys.exit` gives

    main = _entry(name)
    folders = [str(Path(f).resolve()) for f in pythonpath]
    sys.path[:0] = folders
    out, err = io.StringIO(), io.StringIO()
    root = logging.getLogger()
    saved_logging = (root.handlers[:], root.level)
    saved = (sys.argv, os.getcwd(), dict(os.environ), signal.getsignal(signal.SIGTERM), _torch_threads())
    sys.argv = [name, *map(str, args)]
    root.handlers[:] = []  # a fresh process has none: `logging.basicConfig` in a command must take effect
    code = 0
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                sys.exit(main())  # what the generated console script does with the entry point's return value
            except SystemExit as exc:
                code = exit_status(exc)
            except Exception:  # what the interpreter would print and exit with
                traceback.print_exc()
                code = 1
    finally:
        for h in root.handlers:  # the run's handlers (its log file, its console) end with it
            if h not in saved_logging[0]:
                h.close()
        root.handlers[:] = saved_logging[0]
        root.setLevel(saved_logging[1])
        sys.argv = saved[0]
        os.chdir(saved[1])
        os.environ.clear()
        os.environ.update(saved[2])
        signal.signal(signal.SIGTERM, saved[3])
        _set_torch_threads(saved[4])
        _forget(folders)
    return subprocess.CompletedProcess([name, *args], code, out.getvalue(), err.getvalue())


def _torch_threads() -> int | None:
    torch = sys.modules.get("torch")
    return torch.get_num_threads() if torch is not None else None


def _set_torch_threads(n: int | None) -> None:
    torch = sys.modules.get("torch")
    if torch is not None and n is not None and torch.get_num_threads() != n:
        torch.set_num_threads(n)


def _forget(folders: list[str]) -> None:
    """Take `folders` off `sys.path` and drop the modules loaded from them (the next run may write others)."""
    if not folders:
        return
    for f in folders:
        sys.path.remove(f)
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None) or ""
        if any(file.startswith(f + os.sep) for f in folders):
            del sys.modules[name]


class Stages:
    """Offline stages trained once and shared: `run(name)` is the train-offline folder of `presets[name]`.

    Each stage is trained in this process (`offline.train_configured`) under a file lock, so parallel test
    workers train it once; its cache entry lands in `cache`, where a run-online of the same configuration
    with `offline.cache_dir=<cache>` finds it. Tests that damage a stage or its cache entry work on a copy."""

    def __init__(self, root: Path, presets: dict[str, list[str]]) -> None:
        self.root, self.presets = root, presets
        self.cache = root / "cache"
        root.mkdir(parents=True, exist_ok=True)

    def overrides(self, name: str) -> list[str]:
        return [*self.presets[name], f"offline.cache_dir={self.cache}"]

    def run(self, name: str) -> Path:
        from filelock import FileLock

        folder, done = self.root / name, self.root / f"{name}.done"
        with FileLock(str(self.root / f"{name}.lock")):
            if not done.exists():
                from narmax_ctrl import offline

                shutil.rmtree(folder, ignore_errors=True)  # what a failed attempt left
                offline.train_configured(compose("train_offline", *self.overrides(name), "log.progress=false"), folder)
                done.touch()
        return folder

    def result(self, name: str):
        """The `OfflineResult` of a stage, loaded from its folder."""
        from narmax_ctrl import offline

        return offline.load_checkpoints(compose("train_offline", *self.overrides(name)), self.run(name))

    def cache_copy(self, name: str, to: Path) -> Path:
        """A cache folder of its own at `to` holding the entry of stage `name` (to damage or count)."""
        import json

        h = json.loads((self.run(name) / "metrics.json").read_text())["config_hash"]
        shutil.copytree(self.cache / h, to / h)
        return to
