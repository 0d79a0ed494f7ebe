"""docs/results.md, regenerated from the runs this script makes.

    python scripts/results.py [--only SECTION ...] [--jobs N] [--fresh] [--list]

Each section is a declared set of runs of the console commands (`run-online`, `train-offline`; `bench` is
`scripts/bench.py --json`), each into its own folder `outputs/results/<section>/<run-id>/`; a finished run
(its `run.json` says exit 0 and its `metrics.json` is there) is reused unless `--fresh`. The offline stages
are shared through the normal cache (`outputs/cache`), so a stage is trained once: delete a cache entry to
train it again. Then the whole docs/results.md is written: every section from the runs on disk (a run not
made yet reads "not run", a failed one "failed (exit N)"), each line labelled with the knowledge it used.
`--jobs N` runs N at once (each with `OMP_NUM_THREADS=1` when N > 1). Every override the sections use is in
`OVERRIDES` below, and every configuration key read back from a run in `READS`.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import io
import json
import logging
import math
import os
import shutil
import statistics
import subprocess
import sys
import textwrap
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "results.md"
OUT = ROOT / "outputs" / "results"
PLUGIN = ROOT / "examples" / "plugin"
#: the files whose content the figures depend on (a change there marks the commit with `+`)
MEASURED = ("src", "configs", "examples", "scripts/bench.py", "pyproject.toml")

#: every override of every run, by name: `{seed}` is the run's offline seed, `{folder}` its own folder,
#: `{plugin}` the plug-in example's folder (put on `sys.path` for the run)
OVERRIDES: dict[str, tuple[str, ...]] = {
    "seed": ("seed={seed}",),
    "quiet": ("log.progress=false", "log.tensorboard=false", "log.figures=false"),
    "quiet_offline": ("log.progress=false",),
    "own_cache": ("offline.cache_dir={folder}/cache",),
    "1s": ("duration=1",),
    "3s": ("duration=3",),
    "frozen": ("case.adapt=false",),
    "echo_plant": ("offline.model.echo=plant",),
    "echo_off": ("offline.model.echo=off",),
    "paper_preset": ("experiment=paper",),
    "case3_paper": ("case=case3_paper",),
    "oracle": ("case=oracle",),
    "pi": ("case=pi",),
    "case1": ("case=case1",),
    "case2": ("case=case2",),
    "no_delay": ("plant.delay=false",),
    "tank": ("experiment=tank",),
    "measured": ("experiment=buck_measured",),
    "physical": ("scenario=physical",),
    "mismatch": ("scenario=mismatch",),
    "noise": ("plant.noise_std=0.02",),
    "step": ("scenario.reference.kind=step", "scenario.reference.step_initial=0", "scenario.reference.step_final=10"),
    "other_law": ("plant.tau0=0.005", "plant.tau_omega=7", "plant.zeta=0.15"),
    "motor": ("plant=dc_motor", "scenario=motor_square", "hydra.searchpath=[file://{plugin}/conf]"),
}
#: the configuration keys read back from a run's `.hydra/config.yaml`
READS = {
    "Ts": "plant.Ts",
    "tau0": "plant.tau0",
    "tau_omega": "plant.tau_omega",
    "zeta": "plant.zeta",
    "n_samples": "offline.excitation.n_samples",
}
#: what the console commands always get (`bench` is a script with its own arguments)
ALWAYS = {"run-online": ("seed", "quiet"), "train-offline": ("seed", "quiet_offline"), "bench": ()}

#: the knowledge each line used
ESTIMATED = "none (estimated echo)"
BLACK_BOX = "none (black-box)"
SCHEDULE = "known delay schedule (`offline.model.echo=plant`)"
ORACLE = "known plant (oracle)"
STATE = "the plant's measured state (`i_L`, `v_C`)"
NO_MODEL = "none (no model; gains tuned on the buck converter, `scripts/tune_pi.py`)"
NO_MODEL_NEURON = "none (no model)"

#: what each label means (the document's header)
KNOWLEDGE = {
    ESTIMATED: "the model carries the echo `offline.model.echo=estimate` found in the identification record (input, "
    "output and `Ts`; nothing from the plant object), or none where it found none",
    BLACK_BOX: "a model of the output alone (`offline.model.echo=off`)",
    SCHEDULE: "the plant's delay schedule given to the model, its gain estimated",
    ORACLE: "the plant's exact quasi-static inverse (`case=oracle`), with its delay and the scenario's changes",
    STATE: "Case 1's state feedback with the paper's gains",
    NO_MODEL: "a discrete PI on the measured error",
    NO_MODEL_NEURON: "Case 2's adaptive single neuron",
}

SEEDS5 = (0, 1, 2, 3, 4)
WIDTH = 110  # the paragraphs' line length
ONE = (0,)  # a line that reads no offline stage (or a record that has no seed): one run

log = logging.getLogger("results")


# -- declarations ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Line:
    """One line of a section: a command with the overrides `keys` (names in `OVERRIDES`), over `seeds`."""

    id: str
    label: str
    knowledge: str
    keys: tuple[str, ...] = ()
    seeds: tuple[int, ...] = SEEDS5
    command: str = "run-online"

    def run_ids(self) -> list[str]:
        return [f"{self.id}-seed{s}" for s in self.seeds]

    def argv(self, seed: int, folder: Path) -> list[str]:
        """The command's arguments: every override of `ALWAYS` and `keys`, and Hydra's run folder."""
        subs = {"seed": seed, "folder": folder, "plugin": PLUGIN}
        args = [o.format(**subs) for k in (*ALWAYS[self.command], *self.keys) for o in OVERRIDES[k]]
        if self.command == "bench":
            return ["--json", "--cache-dir", str(ROOT / "outputs" / "cache"), *args]
        return [*args, f"hydra.run.dir={folder}"]

    def uses_plugin(self) -> bool:
        return any("{plugin}" in o for k in self.keys for o in OVERRIDES[k])


@dataclass(frozen=True)
class Outcome:
    """What a run left in its folder (`code` None: not run yet)."""

    code: int | None
    metrics: dict[str, Any] | None
    config: dict[str, Any] | None
    record: dict[str, Any]


Results = dict[str, Outcome]  # by run id


@dataclass(frozen=True)
class Section:
    name: str
    title: str
    about: str
    lines: tuple[Line, ...]
    render: Callable[[Section, Results], list[str]]

    def runs(self) -> dict[str, tuple[Line, int]]:
        return {f"{ln.id}-seed{s}": (ln, s) for ln in self.lines for s in ln.seeds}

    def line(self, line_id: str) -> Line:
        (ln,) = [ln for ln in self.lines if ln.id == line_id]
        return ln


# -- reading runs -------------------------------------------------------------------------------------------
def folder_of(section: str, run_id: str, out: Path = OUT) -> Path:
    return out / section / run_id


def outcome(folder: Path) -> Outcome:
    """The run in `folder` as it is on disk."""
    record = _json(folder / "run.json") or {}
    code = record.get("code")
    metrics = _json(folder / "metrics.json") if code == 0 else None
    if code == 0 and metrics is None:
        code = None  # a finished run without its metrics: not usable
    config = None
    cfg_file = folder / ".hydra" / "config.yaml"
    if code == 0 and cfg_file.exists():
        import yaml

        config = yaml.safe_load(cfg_file.read_text(encoding="utf-8"))
    return Outcome(code, metrics, config, record)


def _json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def results_of(section: Section, out: Path = OUT) -> Results:
    return {rid: outcome(folder_of(section.name, rid, out)) for rid in section.runs()}


def read(o: Outcome, key: str) -> Any:
    """A configuration value of the run (`READS[key]`, dotted)."""
    node: Any = o.config
    for part in READS[key].split("."):
        node = node[part]
    return node


# -- running ----------------------------------------------------------------------------------------------
def git_commit() -> str:
    """The commit of the code the runs use (`+` where a tracked file of `MEASURED` differs from it)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", *MEASURED],
            cwd=ROOT,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+" if dirty.strip() else "")


def _init_worker(one_thread: bool) -> None:
    if one_thread:
        os.environ["OMP_NUM_THREADS"] = "1"


def execute(command: str, argv: list[str], folder: str, extra_path: str | None) -> int:
    """Run `command argv` with its output in `folder/console.log`; its exit code. A console command runs in this
    (worker) process, as the generated script would; `bench` in a process of its own."""
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    if command == "bench":
        with open(path / "metrics.json", "w") as out, open(path / "console.log", "w") as err:
            return subprocess.run(
                [sys.executable, str(ROOT / "scripts" / "bench.py"), *argv], cwd=ROOT, stdout=out, stderr=err
            ).returncode
    from importlib.metadata import entry_points

    from narmax_ctrl.cli import exit_status

    (ep,) = [ep for ep in entry_points(group="console_scripts") if ep.name == command]
    if extra_path and extra_path not in sys.path:
        sys.path.insert(0, extra_path)
    root = logging.getLogger()
    saved = root.handlers[:], root.level, sys.argv, os.getcwd()
    root.handlers[:] = []  # a fresh process has none: the command's logging set-up takes effect
    sys.argv = [command, *argv]
    code = 0
    buf = io.StringIO()
    try:
        os.chdir(ROOT)
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            try:
                script = ep.load()
                result = getattr(script, "__wrapped__", script)()  # the entry point, without the process's exit
                code = result if isinstance(result, int) else 0
            except SystemExit as exc:
                code = exit_status(exc)
            except Exception:
                traceback.print_exc()
                code = 1
    finally:
        for h in root.handlers:
            if h not in saved[0]:
                h.close()
        root.handlers[:], sys.argv = saved[0], saved[2]
        root.setLevel(saved[1])
        os.chdir(saved[3])
        (path / "console.log").write_text(buf.getvalue(), encoding="utf-8")
    return code


def _timed(command: str, argv: list[str], folder: str, extra_path: str | None) -> tuple[int, float]:
    t0 = time.perf_counter()
    try:
        code = execute(command, argv, folder, extra_path)
    except Exception:  # the runner itself (a folder it cannot write): the run fails, the script goes on
        traceback.print_exc()
        code = 1
    return code, time.perf_counter() - t0


def run_sections(sections: list[Section], jobs: int, fresh: bool, out: Path = OUT) -> None:
    """Make every run of `sections` that has not finished (all of them with `fresh`)."""
    todo = []
    for sec in sections:
        for rid, (ln, seed) in sec.runs().items():
            folder = folder_of(sec.name, rid, out)
            if not fresh and outcome(folder).code == 0:
                continue
            todo.append((sec.name, rid, ln, folder, ln.argv(seed, folder)))
    todo.sort(key=lambda job: job[2].command != "train-offline")  # the stages first: a run then finds its own
    log.info("%d runs to make (%d workers)", len(todo), jobs)
    commit = git_commit()
    with ProcessPoolExecutor(jobs, initializer=_init_worker, initargs=(jobs > 1,)) as pool:
        futures = {}
        for sec, rid, ln, folder, argv in todo:
            shutil.rmtree(folder, ignore_errors=True)  # a run starts from an empty folder (its own cache too)
            extra = str(PLUGIN) if ln.uses_plugin() else None
            futures[pool.submit(_timed, ln.command, argv, str(folder), extra)] = (sec, rid, ln, folder, argv)
        for n, fut in enumerate(as_completed(futures), 1):
            sec, rid, ln, folder, argv = futures[fut]
            try:
                code, wall = fut.result()
            except Exception as exc:  # a worker that died (a crash in compiled code)
                code, wall = -1, math.nan
                log.error("%s/%s: the worker died: %s", sec, rid, exc)
            record = {
                "command": ln.command,
                "argv": argv,
                "code": code,
                "wall_s": wall,
                "commit": commit,
                "date": datetime.date.today().isoformat(),
            }
            (folder / "run.json").write_text(json.dumps(record, indent=1), encoding="utf-8")
            state = "done" if code == 0 else f"FAILED (exit {code}; {folder / 'console.log'})"
            log.info("[%d/%d] %s/%s: %s in %.0f s", n, len(todo), sec, rid, state, wall)


# -- figures ----------------------------------------------------------------------------------------------
def num(x: float | None) -> str:
    """A figure as the tables print it: three significant digits, a thousands separator, one decimal from 100."""
    if x is None:
        return "n/a"
    if not math.isfinite(x):
        return "diverged"
    a = abs(x)
    if a >= 1000:
        return f"{x:,.0f}"
    if a >= 100:
        return f"{x:.1f}"
    if a == 0:
        return "0"
    return f"{x:.{max(0, 2 - math.floor(math.log10(a)))}f}"


def value(o: Outcome, key: str) -> float | str:
    """The metric `key` (dotted) of a run: a float (inf: diverged), or why there is none."""
    if o.code is None:
        return "not run"
    if o.code != 0:
        return f"failed (exit {o.code})"
    assert o.metrics is not None
    if o.metrics.get("diverged"):
        return math.inf
    node: Any = o.metrics
    for part in key.split("."):
        if not isinstance(node, dict) or node.get(part) is None:
            return "n/a"
        node = node[part]
    return float(node)


def show(v: float | str) -> str:
    return num(v) if isinstance(v, float) else v


def median_worst(values: list[float | str]) -> tuple[str, str]:
    """The median and the largest of a line's figures (a diverged run ranks last); n/a where one is missing."""
    if any(isinstance(v, str) for v in values) or not values:
        return "n/a", "n/a"
    return num(statistics.median(values)), num(max(values))


def seed_rows(
    sec: Section, res: Results, lines: list[str], metric: str = "sum_abs_e", bold: str | None = None
) -> list[str]:
    """Rows `line | per seed | median | worst | max|e| after the first period (worst seed) | knowledge`."""
    rows = []
    for lid in lines:
        ln = sec.line(lid)
        vals = [value(res[r], metric) for r in ln.run_ids()]
        med, worst = median_worst(vals)
        maxes = [value(res[r], "max_abs_e_after_first_period") for r in ln.run_ids()]
        label = ln.label
        if lid == bold:
            label, med = f"**{label}**", f"**{med}**"
        rows.append(
            f"| {label} | {' / '.join(map(show, vals))} | {med} | {worst} | {median_worst(maxes)[1]} | {ln.knowledge} |"
        )
    return rows


def seed_head(unit: str = "V") -> list[str]:
    """The header of `seed_rows`' table (`unit`: of the plant's output)."""
    return [
        f"| line | sum\\|e\\| per seed | median | worst | max\\|e\\| after the first period, worst seed [{unit}] | "
        "knowledge used |",
        "|---|---|---|---|---|---|",
    ]


def run_table(sec: Section, res: Results) -> list[str]:
    """Every line of the section as `seed_rows`, the first one bold."""
    ids = [ln.id for ln in sec.lines if ln.command == "run-online"]
    return [*seed_head(), *seed_rows(sec, res, ids, bold=ids[0])]


def stage_table(sec: Section, res: Results, metric: str = "free_run_nrmse") -> list[str]:
    """The train-offline lines' free-run NRMSE (test part) per seed."""
    rows = [
        "| offline stage | free-run NRMSE, test part, per seed | median | worst | knowledge used |",
        "|---|---|---|---|---|",
    ]
    for ln in sec.lines:
        if ln.command == "train-offline":
            vals = [value(res[r], metric) for r in ln.run_ids()]
            rows.append(
                f"| {ln.label} | {' / '.join(map(show, vals))} | {' | '.join(median_worst(vals))} | {ln.knowledge} |"
            )
    return rows


def schedule_rms(o: Outcome) -> float | None:
    """The RMS difference [samples] of the estimated schedule from the plant's `tau0 (1 + sin(tau_omega t))`
    over the identification record (`t_k = (k + 1) Ts`)."""
    import numpy as np

    e = (o.metrics or {}).get("echo_estimate") or {}
    if not e.get("found") or o.config is None:
        return None
    Ts, tau0, w = read(o, "Ts"), read(o, "tau0"), read(o, "tau_omega")
    t = (np.arange(read(o, "n_samples")) + 1) * Ts
    found = e["tau0"] + e["tau1"] * np.sin(e["omega"] * t + e["phi"])
    return float(np.sqrt(np.mean((found - tau0 * (1 + np.sin(w * t))) ** 2)) / Ts)


def echo_table(sec: Section, res: Results, line_id: str) -> list[str]:
    """Per seed of a train-offline line: the estimated echo against the plant's, and the estimate's time."""
    rows = [
        "| seed | found tau0 / tau1 [ms], omega [rad/s], phi | the plant's tau0 [ms], omega, zeta | "
        "schedule RMS error [samples] | zeta found | free-run NRMSE | estimate / stage [s] | share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rms_all, zetas, shares, fits = [], [], [], []
    for seed, rid in zip(sec.line(line_id).seeds, sec.line(line_id).run_ids(), strict=True):
        o = res[rid]
        if o.code != 0:
            rows.append(f"| {seed} | {show(value(o, 'fit_s'))} | | | | | | |")
            continue
        e = o.metrics.get("echo_estimate") or {}
        plant = f"{1e3 * read(o, 'tau0'):.3g}, {read(o, 'tau_omega'):.3g}, {read(o, 'zeta'):.3g}"
        est, stage = e.get("estimate_s"), o.metrics["fit_s"]
        share = est / stage if est is not None else None
        times = f"{num(est)} / {num(stage)}"
        if not e.get("found"):
            rows.append(
                f"| {seed} | no echo found | {plant} | | | {num(o.metrics['free_run_nrmse'])} | {times} | "
                f"{_pct(share)} |"
            )
            continue
        rms = schedule_rms(o)
        rms_all.append(rms)
        fits.append(o.metrics["free_run_nrmse"])
        zetas.append(e["zeta"])
        shares.append(share)
        law = f"{1e3 * e['tau0']:.3f} / {1e3 * e['tau1']:.3f}, {e['omega']:.4f}, {e['phi']:+.4f}"
        rows.append(
            f"| {seed} | {law} | {plant} | {rms:.2f} | {e['zeta']:.4f} | {num(o.metrics['free_run_nrmse'])} "
            f"| {times} | {_pct(share)} |"
        )
    if rms_all:
        rows.append(
            f"| median | | | {statistics.median(rms_all):.2f} | {statistics.median(zetas):.4f} | "
            f"{num(statistics.median(fits))} | | "
            f"{_pct(statistics.median(shares))} |"
        )
    return rows


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def answer(o: Outcome) -> tuple[str, str, str]:
    """What the echo estimate answered on a stage: the answer, and its one-step and free-run gains."""
    if o.code != 0:
        return show(value(o, "echo_estimate")), "", ""
    e = o.metrics.get("echo_estimate")
    if e is None:
        return "no estimate in metrics.json", "", ""
    gains = tuple(
        "n/a" if g is None else f"{100 * g:.1f} %" for g in (e.get("improvement"), e.get("free_run_improvement"))
    )
    if not e["found"]:
        return "none found", *gains
    return (
        f"echo: tau0 {1e3 * e['tau0']:.3g} ms, tau1 {1e3 * e['tau1']:.3g} ms, omega {e['omega']:.3g}, "
        f"zeta {e['zeta']:.3g}",
        *gains,
    )


# -- the sections' renderings -----------------------------------------------------------------------------
def render_paper(sec: Section, res: Results) -> list[str]:
    return [
        "Paper scenario, 3 s, offline seeds 0-4:",
        "",
        *run_table(sec, res),
        "",
        "The offline stages' plant models:",
        "",
        *stage_table(sec, res),
    ]


def render_echo(sec: Section, res: Results) -> list[str]:
    return echo_table(sec, res, "stage")


def render_no_echo(sec: Section, res: Results) -> list[str]:
    rows = [
        "| record | seed | the estimate's answer | one-step residual lower by | free run lower by |",
        "|---|---|---|---|---|",
    ]
    for ln in sec.lines:
        for seed, rid in zip(ln.seeds, ln.run_ids(), strict=True):
            rows.append(f"| {ln.label} | {seed} | {' | '.join(answer(res[rid]))} |")
    return rows


def render_runs(sec: Section, res: Results) -> list[str]:
    return run_table(sec, res)


def render_noise(sec: Section, res: Results) -> list[str]:
    rows = [
        "| line | measured sum\\|e\\| per seed | median | worst | noise-free sum\\|e\\| per seed | median | worst "
        "| knowledge used |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ln in sec.lines:
        cells = []
        for metric in ("sum_abs_e", "sum_abs_e_noise_free"):
            vals = [value(res[r], metric) for r in ln.run_ids()]
            cells += [" / ".join(map(show, vals)), *median_worst(vals)]
        rows.append(f"| {ln.label} | {' | '.join(cells)} | {ln.knowledge} |")
    return rows


def render_law(sec: Section, res: Results) -> list[str]:
    return [*run_table(sec, res), "", "The law the offline stages found:", "", *echo_table(sec, res, "stage")]


def render_measured(sec: Section, res: Results) -> list[str]:
    o = res[sec.line("stage").run_ids()[0]]
    if o.code != 0:
        return [f"`train-offline experiment=buck_measured`: {show(value(o, 'free_run_nrmse'))}"]
    m = o.metrics
    sel = m.get("model_selection", {})
    cv = sel.get("cv", {})
    noise = sel.get("noise_lags") or []
    rows = [
        "| figure | value |",
        "|---|---|",
        f"| free-run NRMSE, test part (last 20 %) | {num(m['free_run_nrmse'])} (fit {m['fit_percent']:.1f} %) |",
        f"| one-step NRMSE, test part | {num(m['one_step_nrmse'])} |",
        f"| the stage's least-squares ARX: free run / one step | {num(m['arx']['free_run_nrmse'])} / "
        f"{num(m['arx']['one_step_nrmse'])} |",
        f"| chosen structure | degree {sel.get('degree')}, {sel.get('n_terms')} terms: "
        f"{', '.join(f'`{t}`' for t in sel.get('terms', []))}; noise terms "
        f"{'`e ' + ', '.join(map(str, noise)) + '`' if noise else 'none'} |",
        f"| stage time [s] | {num(m['fit_s'])} |",
    ]
    if cv:
        rows.insert(
            -1,
            f"| cross-validation: chosen mean / best mean ({cv.get('folds')} folds) | "
            f"{num(cv['chosen']['mean'])} / {num(cv['best']['mean'])} |",
        )
    return rows


def render_plants(sec: Section, res: Results) -> list[str]:
    return [*seed_head("degC for the tank, rad/s for the motor"), *seed_rows(sec, res, [ln.id for ln in sec.lines])]


def render_speed(sec: Section, res: Results) -> list[str]:
    stage, loop, bench = (res[sec.line(i).run_ids()[0]] for i in ("stage", "loop", "bench"))
    rows = ["| figure | value |", "|---|---|"]
    if stage.code == 0:
        rows.append(
            f"| `train-offline` (a fresh cache): wall / the stage's `fit_s` [s] | "
            f"{num(stage.record.get('wall_s'))} / {num(stage.metrics['fit_s'])} |"
        )
    else:
        rows.append(f"| `train-offline` | {show(value(stage, 'fit_s'))} |")
    rows.append(
        f"| `run-online` (default, 1 s): the loop's real-time factor (`realtime_factor`) | "
        f"{show(value(loop, 'realtime_factor'))} (`{(loop.metrics or {}).get('backend', 'n/a')}` step) |"
    )
    if bench.code != 0:
        return [*rows, "", f"`scripts/bench.py`: {show(value(bench, 'bench_s'))}"]
    out = [
        *rows,
        "",
        f"`scripts/bench.py --json` ({num(bench.metrics.get('bench_s'))} s):",
        "",
        "| figure | us per step | plant steps | other fields |",
        "|---|---|---|---|",
    ]
    for key, fields in bench.metrics.items():
        if not isinstance(fields, dict):
            continue
        other = ", ".join(
            f"{k} {num(v)}"
            for k, v in fields.items()
            if isinstance(v, int | float) and k not in ("us_per_step", "plant_steps")
        )
        out.append(f"| {key} | {num(fields.get('us_per_step'))} | {num(fields.get('plant_steps'))} | {other} |")
    return out


# -- the sections -----------------------------------------------------------------------------------------
def _ln(
    id: str, label: str, knowledge: str, *keys: str, seeds: tuple[int, ...] = SEEDS5, command: str = "run-online"
) -> Line:
    return Line(id, label, knowledge, tuple(keys), seeds, command)


def sections() -> list[Section]:
    """Every section of docs/results.md, in order."""
    s10 = tuple(range(10))
    stage = "train-offline"
    return [
        Section(
            "paper",
            "The paper's comparison (paper scenario `r = 12 sin 30t`, `u` in [-1, 1], 3 s)",
            "`run-online duration=3` on offline seeds 0-4 (`seed=k`): the default Case 3 (the offline stage's "
            "learned inverse as feed-forward, a PI-type correction and robust feedback-error learning, on a "
            "polynomial model that carries the echo it estimated from the record) against itself frozen "
            "(`case.adapt=false`), the same with the plant's known delay schedule and with a black-box model, "
            "the paper-literal preset (`experiment=paper`: the 5-8-1 network, black-box, the paper's online "
            "stage), the paper's online stage on the default stage (`case=case3_paper`), and the reference "
            "lines: the oracle feed-forward, the tuned PI and Cases 1 and 2 at the paper's period 1e-4 s (they "
            "read no offline stage: one run each). `sum|e|` is the paper's `sum_k |e_k|` over the reporting "
            'samples in (0, 3] s; a diverged run reads "diverged" and ranks last. Below, the free-run NRMSE '
            "of each stage's plant model on its test part (`train-offline`, the same stages).",
            (
                _ln("default", "Case 3, default (learning on, the echo estimated from the record)", ESTIMATED, "3s"),
                _ln("frozen", "the same, `case.adapt=false`", ESTIMATED, "3s", "frozen"),
                _ln(
                    "plant",
                    "Case 3, the plant's known delay schedule (`offline.model.echo=plant`)",
                    SCHEDULE,
                    "3s",
                    "echo_plant",
                ),
                _ln("plant_frozen", "the same, `case.adapt=false`", SCHEDULE, "3s", "echo_plant", "frozen"),
                _ln("off", "black-box model (`offline.model.echo=off`), Case 3 default", BLACK_BOX, "3s", "echo_off"),
                _ln("off_frozen", "the same, `case.adapt=false`", BLACK_BOX, "3s", "echo_off", "frozen"),
                _ln("paper_preset", "the paper-literal preset (`experiment=paper`)", BLACK_BOX, "3s", "paper_preset"),
                _ln("case3_paper", "`case=case3_paper` (the paper's online stage)", ESTIMATED, "3s", "case3_paper"),
                _ln("oracle", "oracle feed-forward", ORACLE, "3s", "oracle", seeds=ONE),
                _ln("pi", "discrete PI (`case=pi`)", NO_MODEL, "3s", "pi", seeds=ONE),
                _ln("case1", "Case 1, eq. (38) (`case=case1`)", STATE, "3s", "case1", seeds=ONE),
                _ln("case2", "Case 2, eq. (39) (`case=case2`)", NO_MODEL_NEURON, "3s", "case2", seeds=ONE),
                _ln("stage", "the default (the echo estimated)", ESTIMATED, command=stage),
                _ln("stage_plant", "`offline.model.echo=plant`", SCHEDULE, "echo_plant", command=stage),
                _ln("stage_off", "`offline.model.echo=off`", BLACK_BOX, "echo_off", command=stage),
                _ln("stage_paper", "`experiment=paper` (the network)", BLACK_BOX, "paper_preset", command=stage),
            ),
            render_paper,
        ),
        Section(
            "echo",
            "The echo estimated from the record",
            "`train-offline seed=k`, k = 0-4 (the default `offline.model.echo=estimate`, `offline/echo_estimate.py`: "
            "input, output and `Ts` only): the delay schedule `tau0 + tau1 sin(omega t + phi)` and the gain "
            "`zeta` the estimate found, against the plant's law `tau0 (1 + sin(tau_omega t))` read from the "
            "run's configuration; the schedule's RMS error over the identification record, in samples; the "
            "estimate's time (`echo_estimate.estimate_s`) against the whole stage's (`fit_s`).",
            (_ln("stage", "the default", ESTIMATED, command=stage),),
            render_echo,
        ),
        Section(
            "no_echo",
            "Plants without an echo",
            "What `offline.model.echo=estimate` answers where there is no echo to find: the buck converter without "
            "its delayed term (`train-offline plant.delay=false`) and the heated tank (`experiment=tank`), "
            "seeds 0-4, and the measured buck record (`experiment=buck_measured`, which has no seed). An echo "
            "is kept where it lowers the validation one-step residual or the free run by "
            '`offline.model.echo_estimate.min_gain`; otherwise "none found" and the model is the black-box one.',
            (
                _ln("no_delay", "buck, `plant.delay=false`", ESTIMATED, "no_delay", command=stage),
                _ln("tank", "heated tank, `experiment=tank`", ESTIMATED, "tank", command=stage),
                _ln("measured", "measured buck record", ESTIMATED, "measured", seeds=ONE, command=stage),
            ),
            render_no_echo,
        ),
        Section(
            "physical",
            "Physical scenario (`12 + 4 sin 30t`, `u` in [0, 1]), 1 s",
            "`run-online scenario=physical duration=1` on offline seeds 0-9: the default Case 3 against itself "
            "frozen, the oracle and the PI (one run each). The plant starts at rest and the reference at 12 V.",
            (
                _ln("default", "Case 3, default", ESTIMATED, "physical", "1s", seeds=s10),
                _ln("frozen", "the same, `case.adapt=false`", ESTIMATED, "physical", "1s", "frozen", seeds=s10),
                _ln("oracle", "oracle feed-forward", ORACLE, "physical", "1s", "oracle", seeds=ONE),
                _ln("pi", "discrete PI (`case=pi`)", NO_MODEL, "physical", "1s", "pi", seeds=ONE),
            ),
            render_runs,
        ),
        Section(
            "mismatch",
            "Mismatch scenario (load 6 to 4 Ohm at 1 s, supply 30 to 26 V at 2 s), 3 s",
            "`run-online scenario=mismatch duration=3` on offline seeds 0-4: changes of the plant the offline "
            "data never saw. The default Case 3 against itself frozen and the PI (one run).",
            (
                _ln("default", "Case 3, default", ESTIMATED, "mismatch", "3s"),
                _ln("frozen", "the same, `case.adapt=false`", ESTIMATED, "mismatch", "3s", "frozen"),
                _ln("pi", "discrete PI (`case=pi`)", NO_MODEL, "mismatch", "3s", "pi", seeds=ONE),
            ),
            render_runs,
        ),
        Section(
            "noise",
            "Measurement noise (`plant.noise_std=0.02`), paper scenario, 3 s",
            "`run-online plant.noise_std=0.02 duration=3` on offline seeds 0-4 (the noise is in the "
            "identification record as well: each seed trains its own noisy stage): the default Case 3 and "
            "itself frozen; `sum|e|` of the measured output (what the sensor shows) beside "
            "`sum_abs_e_noise_free`, of the output before the noise (what the loop achieves).",
            (
                _ln("default", "Case 3, default", ESTIMATED, "noise", "3s"),
                _ln("frozen", "the same, `case.adapt=false`", ESTIMATED, "noise", "3s", "frozen"),
            ),
            render_noise,
        ),
        Section(
            "step",
            "Step reference from 0 to 10 V at t = 0",
            "`run-online scenario.reference.kind=step scenario.reference.step_initial=0 "
            "scenario.reference.step_final=10` (the paper scenario's bounds) on offline seeds 0-2, over 1 s and "
            "3 s: the default Case 3 against itself frozen. The reference has no period, so the max error is "
            "over the whole run.",
            (
                _ln("default_1s", "Case 3, default, 1 s", ESTIMATED, "step", "1s", seeds=(0, 1, 2)),
                _ln("frozen_1s", "the same, `case.adapt=false`", ESTIMATED, "step", "1s", "frozen", seeds=(0, 1, 2)),
                _ln("default_3s", "Case 3, default, 3 s", ESTIMATED, "step", "3s", seeds=(0, 1, 2)),
                _ln("frozen_3s", "the same, `case.adapt=false`", ESTIMATED, "step", "3s", "frozen", seeds=(0, 1, 2)),
            ),
            render_runs,
        ),
        Section(
            "law",
            "Another delay law (`tau0` 5 ms, `tau_omega` 7 rad/s, `zeta` 0.15), paper scenario, 3 s",
            "The converter with another echo (`plant.tau0=0.005 plant.tau_omega=7 plant.zeta=0.15`; its law is "
            "always `tau0 (1 + sin(tau_omega t))`), `run-online duration=3` on offline seeds 0-4: the default "
            "Case 3 against itself frozen, and the law each stage's estimate found.",
            (
                _ln("default", "Case 3, default", ESTIMATED, "other_law", "3s"),
                _ln("frozen", "the same, `case.adapt=false`", ESTIMATED, "other_law", "3s", "frozen"),
                _ln("stage", "the stage", ESTIMATED, "other_law", command=stage),
            ),
            render_law,
        ),
        Section(
            "measured",
            "The measured buck record (`train-offline experiment=buck_measured`)",
            "SysIdentPy's measured converter (`buck_id.csv`, 1,001 samples at 1e-5 s, output quantised to "
            "0.2 V): the plant model chosen by blocked cross-validation on the first 80 % and its free run on "
            "the last 20 %, which no choice saw.",
            (_ln("stage", "the preset", ESTIMATED, "measured", seeds=ONE, command=stage),),
            render_measured,
        ),
        Section(
            "plants",
            "Other plants through the same pipeline (seed 0, default configuration)",
            "The heated tank (`experiment=tank`, 900 s) and the shipped DC-motor plug-in (`examples/plugin`, "
            "its README: `plant=dc_motor scenario=motor_square`, 6 s): the default Case 3 against the PI "
            "(`case=pi`, whose gains are the buck converter's).",
            (
                _ln("tank", "heated tank, Case 3 default", ESTIMATED, "tank", seeds=ONE),
                _ln("tank_pi", "heated tank, `case=pi`", NO_MODEL, "tank", "pi", seeds=ONE),
                _ln("motor", "DC motor, Case 3 default", ESTIMATED, "motor", seeds=ONE),
                _ln("motor_pi", "DC motor, `case=pi`", NO_MODEL, "motor", "pi", seeds=ONE),
            ),
            render_plants,
        ),
        Section(
            "speed",
            "Speed",
            "The default `train-offline` into a fresh cache (its wall time and the stage's own `fit_s`), the "
            "default `run-online` (1 s, the paper scenario) and its loop's real-time factor, and "
            "`scripts/bench.py --json` (each figure as a ratio to the plant step measured beside it; the "
            "absolute times move with the machine's load).",
            (
                _ln("stage", "train-offline", ESTIMATED, "own_cache", seeds=ONE, command=stage),
                _ln("loop", "run-online", ESTIMATED, seeds=ONE),
                _ln("bench", "scripts/bench.py", ESTIMATED, seeds=ONE, command="bench"),
            ),
            render_speed,
        ),
    ]


# -- the document -----------------------------------------------------------------------------------------
def commits(res: Results) -> str:
    """The commits and dates the section's finished runs were made at."""
    made = sorted({(o.record.get("commit", "?"), o.record.get("date", "?")) for o in res.values() if o.code == 0})
    return ", ".join(f"{c} ({d})" for c, d in made) or "none yet"


def render_section(sec: Section, res: Results) -> str:
    done = sum(o.code == 0 for o in res.values())
    return "\n".join(
        [
            f"## {sec.title}",
            "",
            textwrap.fill(sec.about, WIDTH, break_on_hyphens=False),
            "",
            *sec.render(sec, res),
            "",
            f"Runs: `python scripts/results.py --only {sec.name}`, {done} of {len(res)} finished "
            f"(`outputs/results/{sec.name}/`), made at {commits(res)}.",
            "",
        ]
    )


HEADER = """# Results

Generated by `scripts/results.py` from the runs it makes (do not edit by hand: `python scripts/results.py`
writes this file whole) at commit {commit} on {date}, on a machine with {cores} cores. Every figure below
is from those runs, on the default configuration (the full plant: load uncertainty and the delayed
output; `Ts = 1e-4`; every metric on the 1e-4 s reporting grid) unless its line says otherwise; offline
seeds are `seed=k`. `sum|e|` is the paper's `sum_k |e_k|` over the reporting samples in `(0, T]`,
`max|e|` the largest error after the first reference period (0.209 s for `r = 12 sin 30t`). Each line
names the knowledge it used:

{labels}

The studies of the other scripts are in their own documents: [`paper_comparison.md`](paper_comparison.md)
(`scripts/paper_comparison.sh`: seed 0 over 1 s and 3 s, the periods 1e-4 and 1e-5 s, the paper's
online stage taken apart), [`robustness_study.md`](robustness_study.md), [`offline_study.md`](offline_study.md),
[`identification.md`](identification.md) (the identification floor, the residual tests, the peers,
`ts-analysis`, the measured record's protocols) and [`performance.md`](performance.md); why the defaults
are what they are: [`interpretation.md`](interpretation.md).
"""


def render(secs: list[Section], out: Path = OUT) -> str:
    labels = "\n".join(f"- {k}: {what}" for k, what in KNOWLEDGE.items())
    head = HEADER.format(
        commit=git_commit(), date=datetime.date.today().isoformat(), cores=os.cpu_count(), labels=labels
    )
    return "\n".join([head, *(render_section(s, results_of(s, out)) for s in secs)]).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", metavar="SECTION", help="make the runs of these sections only")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (default 1)")
    ap.add_argument("--fresh", action="store_true", help="make every run again, finished or not")
    ap.add_argument("--list", action="store_true", help="list the sections and their runs, then stop")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    secs = sections()
    names = [s.name for s in secs]
    if args.list:
        for s in secs:
            done = sum(o.code == 0 for o in results_of(s).values())
            print(f"{s.name:10s} {len(s.runs()):3d} runs ({done} finished)  {s.title}")
        return 0
    unknown = sorted(set(args.only or ()) - set(names))
    if unknown or args.jobs < 1:
        ap.error(
            f"unknown section {', '.join(unknown)} (the sections: {', '.join(names)})"
            if unknown
            else "--jobs must be at least 1"
        )
    chosen = [s for s in secs if args.only is None or s.name in args.only]
    t0 = time.perf_counter()
    run_sections(chosen, args.jobs, args.fresh)
    DOC.write_text(render(secs), encoding="utf-8")
    log.info("wrote %s in %.0f s", DOC.relative_to(ROOT), time.perf_counter() - t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
