"""Console entry points (Hydra apps): `run-online`, `train-offline`, `export-c`, `ts-analysis`, `validate-model`.

Kept thin: compose, type-check and validate the config, call the Hydra-free pipeline, turn user mistakes
into one logged line and a non-zero exit. The configuration is checked on light modules; each command's
pipeline (torch, numba, matplotlib, TensorBoard) is imported inside the function `_call` runs once it has
passed, so a refused configuration loads none of them.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .artifacts import REFUSED, CheckpointError, check_creatable
from .config import ConfigError, composition_message, given_unused, in_schema, register_configs, unused_keys, validate
from .plants.guard import PluginError

if TYPE_CHECKING:
    from .offline import OfflineResult

log = logging.getLogger("narmax_ctrl")

register_configs()

#: torch's OpenMP threads sleep as each parallel region ends instead of spinning (read when torch loads, so
#: here, before any pipeline imports it; a value the user set stays): on a machine shared with other jobs,
#: spinning threads wait for each other's time slices, and the offline stage's thousands of small regions
#: take several times longer; the numbers are the same (docs/performance.md, "The offline stage")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

EXIT_USAGE = 2  # a mistake in the configuration or a part not available
#: run-online: the plant or a plug-in controller failed mid-run (a method raised or returned an unusable
#: value); partial results written
EXIT_PLANT = 3
EXIT_INTERRUPTED = 130  # Ctrl-C, as a shell reports SIGINT
EXIT_TERMINATED = 143  # SIGTERM (what SLURM and `timeout` send), as a shell reports it


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be: every stage that keeps its partial results on Ctrl-C keeps them."""


_terminated = False


def _on_sigterm(signum: int, frame: Any) -> None:
    global _terminated
    _terminated = True
    raise Terminated()


def _stop_code() -> int:
    return EXIT_TERMINATED if _terminated else EXIT_INTERRUPTED


def _one_thread_in_parallel_jobs() -> None:
    """Jobs of a parallel launcher share the cores: one torch thread each (torch takes every core by default)."""
    launcher = str(HydraConfig.get().launcher.get("_target_", ""))
    if "joblib" in launcher or "submitit" in launcher:
        import torch  # only here: a single job's refused configuration loads no torch

        torch.set_num_threads(1)


class RefusedJobs(Callback):
    """After a sweep: list the jobs whose configuration was refused and exit with 2 if there were any."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        notes = sorted(Path(config.hydra.sweep.dir).glob(f"*/{REFUSED}"))
        if notes:
            for note in notes:
                log.error("job %s refused: %s", note.parent.name, note.read_text().strip())
            log.error("%d job(s) of the sweep were refused; the others finished", len(notes))
            sys.exit(EXIT_USAGE)


def _refuse_added_keys(cfg: DictConfig) -> None:
    """`+key=value`, and `++key=value` for a key the schema does not have, add a key the commands never read
    (Hydra accepts it and it is then ignored): refuse it."""
    groups = HydraConfig.get().runtime.choices
    for o in HydraConfig.get().overrides.task:
        key = o.lstrip("+").split("=", 1)[0]
        if not o.startswith("+") or key in groups or key.split(".", 1)[0] == "hydra":
            continue  # `+group=option` adds a group's option
        if not o.startswith("++") or not in_schema(cfg, key):
            raise ConfigError(f"invalid configuration: {o} adds a key the schema does not have; write key=value "
                              "for an existing key (list them with --cfg job)")  # fmt: skip


def _to_object(cfg: DictConfig):
    _refuse_added_keys(cfg)
    try:
        c = OmegaConf.to_object(cfg)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"invalid configuration: {composition_message(exc)}") from exc
    choices = HydraConfig.get().runtime.choices
    for group in ("plant", "case"):  # a plug-in without a `name` is called by its option (plant=<name>)
        node = getattr(c, group, None)
        if isinstance(node, dict) and "name" not in node and choices.get(group):
            node["name"] = choices[group]
    return c


def _warn_unused(c: Any) -> None:
    """A warning for each key given on the command line that this command, so configured, does not read."""
    command = HydraConfig.get().job.name.replace("_", "-")
    for key, why in given_unused(list(HydraConfig.get().overrides.task), unused_keys(c)):
        log.warning("%s is not used by %s here (%s); it is ignored", key, command, why)


def _call(cfg: DictConfig, fn: Callable[[Any, Path], Any], interrupted: str) -> tuple[Path, Any]:
    """Type-check and validate the config, run `fn(config, out_dir)`, turn user mistakes and Ctrl-C into a line
    and an exit."""
    out = Path(HydraConfig.get().runtime.output_dir)
    (out / REFUSED).unlink(missing_ok=True)  # a note of an earlier refused run in this folder
    _one_thread_in_parallel_jobs()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        c = _to_object(cfg)
        _warn_unused(c)
        validate(c)  # as the pipeline starts, before it is imported
        return out, fn(c, out)
    # OSError: a full disk, a folder that cannot be written; PluginError: a plug-in failed before the loop (the
    # offline stage's probe or excitation run, a reference; the loop keeps its partial run itself)
    except (ConfigError, CheckpointError, PluginError, OSError) as exc:
        log.error("%s", exc)
        # noted in the folder, so that an older run's results there are not taken for this one's (compare
        # skips the folder); in a sweep the other jobs go on and the refusals are reported at the end
        with contextlib.suppress(OSError):
            (out / REFUSED).write_text(f"{' '.join(HydraConfig.get().overrides.task)}: {exc}\n")
        if HydraConfig.get().mode != RunMode.MULTIRUN:
            sys.exit(EXIT_USAGE)
        return out, None
    except KeyboardInterrupt:
        log.error(("terminated (SIGTERM): " if _terminated else "") + interrupted, out)
        sys.exit(_stop_code())


@hydra.main(version_base="1.3", config_path="pkg://narmax_ctrl.conf", config_name="run_online")
def run_online(cfg: DictConfig) -> float | None:
    """Run one closed-loop experiment; returns `sum_abs_e` (for sweepers)."""

    def go(c: Any, run_dir: Path) -> dict[str, Any]:
        from . import experiment

        return experiment.run_online(c, run_dir)

    # Ctrl-C inside the loop is handled there (it saves the partial run); this catches the rest
    out, m = _call(cfg, go, "interrupted before the loop started or while writing results in %s")
    if m is None:  # refused inside a sweep
        return None
    # the line naming the fault and the results folder is logged (experiment.run_online)
    if m["plant_failed"] or m["controller_failed"]:
        if HydraConfig.get().mode != RunMode.MULTIRUN:
            sys.exit(EXIT_PLANT)
        return None
    stopped = "interrupted" if m["interrupted"] else "diverged"
    sae = f"n/a ({stopped})" if m["sum_abs_e"] is None else f"{m['sum_abs_e']:.6g}"
    log.info(
        "%s: sum|e| = %s, rms e = %s, max|e| = %s (after %.3g s), realtime x%.3g; results in %s",
        m["case"],
        sae,
        _fmt(m["rms_e"]),
        _fmt(m["max_abs_e_after_first_period"]),
        m["settle_s"],
        m["realtime_factor"] or 0.0,
        out,
    )
    if m["interrupted"]:
        if _terminated:
            log.error("terminated (SIGTERM): the partial run is in %s", out)
        sys.exit(_stop_code())
    return m["sum_abs_e"]


def _free_run_words(m: dict[str, Any]) -> str:
    """The free-run figure of a metrics or validation dict in words: its NRMSE and fit, or where it diverged."""
    hit = m.get("free_run_diverged_at")
    if hit is not None:
        return f"free run diverged (left [{hit['bound'][0]:.4g}, {hit['bound'][1]:.4g}] at sample {hit['sample']})"
    return f"free-run NRMSE {m['free_run_nrmse']:.4g} (fit {m['fit_percent']:.1f} %)"


@hydra.main(version_base="1.3", config_path="pkg://narmax_ctrl.conf", config_name="train_offline")
def train_offline(cfg: DictConfig) -> float | None:
    """Offline stage: identify the plant model, train the inverse controller; returns the free-run NRMSE."""
    stopped = "train-offline interrupted; what was trained is in %s, nothing in the cache"

    def go(c: Any, run_dir: Path) -> OfflineResult:
        from .offline import cache

        return cache.train_configured(c, run_dir)

    out, res = _call(cfg, go, stopped)
    if res is None:
        return None
    m = res.metrics
    arx = m["arx"]
    model = (f"plant model: {_free_run_words(m)}, one-step NRMSE {m['one_step_nrmse']:.4g} "
             f"(ARX: {arx['free_run_nrmse']:.4g}, {arx['one_step_nrmse']:.4g})")  # fmt: skip
    if res.controller is None:
        log.info("%s; %.1f s; model and validation written to %s", model, m["fit_s"], out)
        return m["free_run_nrmse"]
    s = m["controller_structure"]
    log.info("%s; controller (%s): S = %.3f, du/dy * b0 = %.3f, %s; %.1f s", model, m["controller_training"],
             s["sum_past_u_sensitivity"], s["inverse_gain_ratio"], "accepted" if s["accepted"] else "NOT accepted",
             m["fit_s"])  # fmt: skip
    log.info("checkpoints written to %s (cache) and %s", res.cache_dir.resolve(), out)
    return m["free_run_nrmse"]


@hydra.main(version_base="1.3", config_path="pkg://narmax_ctrl.conf", config_name="validate_model")
def validate_model(cfg: DictConfig) -> float | None:
    """A plant model of a train-offline folder against a measured record: NRMSE, fit %, correlation tests."""

    def go(c: Any, run_dir: Path) -> dict[str, Any]:
        from . import assess

        return assess.validate_model(c, run_dir)

    out, rep = _call(cfg, go, "validate-model interrupted (%s)")
    if rep is None:
        return None
    failed = [name for name, t in rep["correlation"]["tests"].items() if not t["passed"]]
    log.info("%s, one-step NRMSE %.4g on %d samples; correlation tests: %s; validation.json and figures in %s",
             _free_run_words(rep), rep["one_step_nrmse"], rep["n_samples"],
             "all inside" if not failed else "outside: " + ", ".join(failed), out)  # fmt: skip
    return rep["free_run_nrmse"]


@hydra.main(version_base="1.3", config_path="pkg://narmax_ctrl.conf", config_name="export_c")
def export_c(cfg: DictConfig) -> None:
    """Write the Case 3 controller of this configuration as a C99 library, compile and check it."""

    def go(c: Any, run_dir: Path) -> dict:  # c: an ExportConfig
        from . import experiment

        return experiment.export(c, Path(c.export.out_dir) if c.export.out_dir else run_dir, run_dir)

    _, report = _call(cfg, go, "export-c interrupted (%s)")
    if report is None:
        return
    built = f"; compiled warning-free with {report['compiler']}" if report["compiler"] else "; no C compiler found"
    log.info("wrote %s and %s (%s): state %s bytes, constants %d bytes%s", report["header"], report["source"],
             report["dtype"], report["state_bytes"], report["constant_bytes"], built)  # fmt: skip


@hydra.main(version_base="1.3", config_path="pkg://narmax_ctrl.conf", config_name="ts_analysis")
def ts_analysis(cfg: DictConfig) -> None:
    """Sampling-time analysis (Remark 1, Fig. 1): model error against Ts, CSP, UBSP, stability limits."""

    def go(c: Any, run_dir: Path) -> dict[str, Any]:
        from . import analysis

        return analysis.ts_study(c, run_dir)

    out, res = _call(cfg, go, "ts-analysis interrupted; the periods done so far are logged in %s")
    if res is None:
        return
    lim = res["stability_limit"]
    log.info("CSP %s s, UBSP %s s; stability limit Case 1 %s s, PI %s s; figure and JSON in %s",
             _fmt(res.get("csp")), _fmt(res.get("ubsp")), _fmt(lim["case1"]), _fmt(lim["pi"]), out)  # fmt: skip


def _output_dirs_writable(argv: list[str]) -> bool:
    """Before Hydra starts: the run or sweep folder asked for (or ./outputs) could be created and written.

    Nothing is created here (a refused command leaves no folder); a value with an interpolation
    (`${now:...}`) is left to Hydra and checked once the job runs."""
    given = [a.split("=", 1) for a in argv if a.lstrip("+").startswith(("hydra.run.dir=", "hydra.sweep.dir="))]
    dirs = []
    for key, value in given:
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
            value = value[1:-1]  # Hydra's quoted form: hydra.run.dir='my runs/a'
        if not value.strip():
            print(f"error: {key.lstrip('+')} is empty; give a folder (it would write into the working directory)",
                  file=sys.stderr)  # fmt: skip
            return False
        if "${" not in value:
            dirs.append(value)
    for d in dirs if given else ["outputs"]:
        try:
            check_creatable(Path(d))
        except PermissionError as exc:
            print(f"error: the output {exc}; choose another with hydra.run.dir=... (or hydra.sweep.dir=...)",
                  file=sys.stderr)  # fmt: skip
            return False
    return True


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def _overrides_named(argv: list[str]) -> bool:
    """Before Hydra starts: every override names a key (`=value` alone makes Hydra raise a traceback)."""
    for a in argv:
        if a.lstrip("+~").startswith("="):
            print(f"error: the override {a!r} names no key; write key=value", file=sys.stderr)
            return False
    return True


def _main(app: Callable[[], Any]) -> None:
    """Run a Hydra app with its mistakes as one line and exit code 2: the arguments and run folders checked
    before Hydra starts, a composition error (unknown key, wrong type, missing option) caught from Hydra."""
    argv = sys.argv[1:]
    if not (_overrides_named(argv) and _output_dirs_writable(argv)):
        sys.exit(EXIT_USAGE)
    if os.environ.get("HYDRA_FULL_ERROR") == "1":  # the user asked for Hydra's own report
        app()
        return
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra raises its errors here instead of printing several lines
    try:
        app()
    except (HydraException, OmegaConfBaseException) as exc:
        print(f"error: invalid configuration: {composition_message(exc)}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def exit_status(exc: SystemExit) -> int:
    """The status the interpreter ends a process with for `exc`, printing a message code to stderr as it does."""
    if exc.code is not None and not isinstance(exc.code, int):
        print(exc.code, file=sys.stderr)
    return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)


def _process(main: Callable[[], None]) -> Callable[[], None]:
    """`main` as a console script's whole process: run it, flush the output streams and the log handlers, and
    end the process with its exit code, without the interpreter's teardown of every module it loaded (about
    a second once torch is in). Its files are closed by then (`artifacts` writes each whole, atomically).
    An uncaught exception leaves as usual, with its traceback. In-process callers (the tests) call
    `__wrapped__`, the entry point itself."""

    @functools.wraps(main)
    def script() -> None:
        try:
            main()
            code = 0
        except SystemExit as exc:
            code = exit_status(exc)
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    return script


def run_online_main() -> None:
    """Console entry point of `run-online`."""
    _main(run_online)


def train_offline_main() -> None:
    """Console entry point of `train-offline`."""
    _main(train_offline)


def export_c_main() -> None:
    """Console entry point of `export-c`."""
    _main(export_c)


def ts_analysis_main() -> None:
    """Console entry point of `ts-analysis`."""
    _main(ts_analysis)


def validate_model_main() -> None:
    """Console entry point of `validate-model`."""
    _main(validate_model)


#: the console scripts (`pyproject.toml`): each entry point as a process of its own
run_online_script = _process(run_online_main)
train_offline_script = _process(train_offline_main)
export_c_script = _process(export_c_main)
ts_analysis_script = _process(ts_analysis_main)
validate_model_script = _process(validate_model_main)
