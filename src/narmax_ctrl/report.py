"""`compare` (alias `summarize`): gather finished runs (a multirun folder, or several) into one table and figures.

    compare outputs/multirun/run_online/<date>_<time> [more folders] [--out DIR]

Every folder below the given ones that holds a `metrics.json` is one run. The
table ranks runs by `sum |e_k|`; a run that diverged or stopped early ranks
last whatever its partial sum (it has none: `sum_abs_e` is null). Figures:

- `fig5_comparison.png`: outputs against the reference, a detail view, `e_k`
  and the running `sum |e_k|` of every run (Fig. 5);
- `fig3_case3_<run>.png`: Case 3's six panels: sums of `W_P` and `W_C`, the
  tracking, the model error, `u_X` and the total `u` (Fig. 3);
- `fig4_case2_<run>.png`: Case 2's tracking and its parameters `phi, a, b` (Fig. 4);
- `sweep_<key>.png`: for every override that differs between the runs, each
  metric against its values.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import artifacts, plots
from .artifacts import REFUSED

log = logging.getLogger(__name__)

COLUMNS = ("rank", "run", "case", "scenario", "Ts", "duration_s", "sum_abs_e", "rms_e",
           "max_abs_e_after_first_period", "u_saturated_fraction", "diverged", "realtime_factor")  # fmt: skip


@dataclass
class Run:
    folder: Path
    label: str
    metrics: dict
    traj: dict[str, np.ndarray]
    overrides: dict[str, str]

    @property
    def sort_key(self) -> tuple[int, float]:
        """Finished runs by `sum_abs_e`; a diverged, stopped or sum-less run after every one of them."""
        s = self.metrics.get("sum_abs_e")
        if self.metrics.get("diverged") or s is None:
            return (1, math.inf)
        return (0, s)


def _overrides(folder: Path) -> list[str]:
    f = folder / ".hydra" / "overrides.yaml"
    if not f.is_file():
        return []
    return [ln[2:].strip() for ln in f.read_text().splitlines() if ln.startswith("- ")]


#: the trajectory arrays each figure reads
FIGURE_ARRAYS = {"case3": ("ctrl_W_P_sum", "ctrl_W_C_sum", "ctrl_yhat", "ctrl_u_X", "ctrl_s", "u"),
                 "case2": ("ctrl_phi", "ctrl_a", "ctrl_b")}  # fmt: skip


#: the metrics that are sums, norms or fractions of magnitudes: a negative one is not a run's
NON_NEGATIVE = ("duration_s", "sum_abs_e", "rms_e", "max_abs_e_after_first_period", "u_saturated_fraction",
                "realtime_factor")  # fmt: skip
#: the error metrics: one that is not finite (JSON's Infinity or NaN) is a run that diverged
ERROR_METRICS = ("sum_abs_e", "rms_e", "max_abs_e_after_first_period")


def _diverged_where(m: dict) -> dict:
    """The metrics of a run that diverged, or whose error metrics are infinite or NaN, as those of a diverged
    run: `diverged` true, no `sum_abs_e` (a partial or infinite sum is no result to rank), the non-finite
    ones null."""
    bad = [k for k in ERROR_METRICS if isinstance(m.get(k), float) and not math.isfinite(m[k])]
    if not bad and not m.get("diverged"):
        return m
    return m | dict.fromkeys(bad) | {"sum_abs_e": None, "diverged": True}


def _check_run(m: object, traj: dict[str, np.ndarray]) -> None:
    """Raise `ValueError` naming the field when `metrics.json` or `trajectory.npz` is not a run's."""
    if not isinstance(m, dict) or not {"case", "Ts"} <= set(m) or not {"t", "r", "y"} <= set(traj):
        raise ValueError("metrics.json or trajectory.npz lacks the fields of a run")
    if not isinstance(m["case"], str):
        raise ValueError(f"metrics.json: case is {m['case']!r}, not a name")
    for key in COLUMNS[4:]:  # Ts, duration_s, the metrics
        v = m.get(key)
        if key == "diverged" or (v is None and key != "Ts"):
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or (key == "Ts" and not v > 0):
            raise ValueError(f"metrics.json: {key} is {v!r}, not a number" + (" > 0" if key == "Ts" else ""))
        if key in NON_NEGATIVE and v < 0:  # NaN and inf pass here: a run that diverged (`_diverged_where`)
            raise ValueError(f"metrics.json: {key} is {v!r}; it cannot be negative")
    if not (m.get("diverged") is None or isinstance(m["diverged"], bool)):
        raise ValueError(f"metrics.json: diverged is {m['diverged']!r}, not true or false")
    n = traj["t"].shape
    for key, a in traj.items():
        if a.ndim != 1 or a.shape != n or not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
            raise ValueError(f"trajectory.npz: array {key!r} is {a.dtype} of shape {a.shape}; the arrays of a run "
                             f"are 1-D numbers of one length (t has {n})")  # fmt: skip
    if not n[0]:
        raise ValueError("trajectory.npz: no samples")


def find_runs(folders: list[Path]) -> list[Run]:
    """Every run below `folders` (a folder holding `metrics.json`), best first, stopped runs last."""
    runs = []
    seen: set[Path] = set()
    for root in folders:
        if not root.exists():
            raise FileNotFoundError(f"no such folder: {root.resolve()}")
        if not root.is_dir():
            raise FileNotFoundError(f"{root.resolve()} is a file; give the run or multirun folder")
        for mf in sorted(root.rglob("metrics.json")):
            folder = mf.parent
            if folder.resolve() in seen:
                log.warning("%s is given twice (or lies below another folder given); counted once", folder)
                continue
            seen.add(folder.resolve())
            if not (folder / "trajectory.npz").is_file():
                continue  # an offline stage trained along the way, or an unfinished run
            if (folder / REFUSED).is_file():
                log.warning("skipping %s: its last run was refused (%s); the results there are an older run's",
                            folder, REFUSED)  # fmt: skip
                continue
            try:
                m = json.loads(mf.read_text())
                if not zipfile.is_zipfile(folder / "trajectory.npz"):
                    raise ValueError("trajectory.npz is not an .npz file")
                with np.load(folder / "trajectory.npz", allow_pickle=False) as z:
                    traj = {k: np.asarray(z[k]) for k in z.files}
                _check_run(m, traj)
                m = _diverged_where(m)
                overrides = _overrides(folder)
            except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # UnicodeDecodeError is a ValueError
                log.warning("skipping %s: unreadable run (%s)", folder, str(exc).splitlines()[0] if str(exc) else exc)
                continue
            ov = [o for o in overrides if not o.startswith(("hydra.", "log.", "case=", "duration="))]
            preset = next((o[5:] for o in overrides if o.startswith("case=")), m["case"]) or m["case"]  # case3_paper
            label = f"{preset} Ts={m['Ts']:g}" + (f" ({', '.join(ov)})" if ov else "")
            kv = dict(o.split("=", 1) for o in overrides if "=" in o and not o.startswith("hydra."))
            runs.append(Run(folder, label, m, traj, kv))
    if not runs:
        raise FileNotFoundError(f"no finished runs (metrics.json + trajectory.npz) below {[str(f) for f in folders]}")
    return sorted(runs, key=lambda r: r.sort_key)


def table(runs: list[Run]) -> list[dict]:
    rows = []
    for i, r in enumerate(runs, 1):
        m = r.metrics
        rows.append({"rank": i, "run": r.label, **{k: m.get(k) for k in COLUMNS[2:]}})
    return rows


def _fmt(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def markdown(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(row[c]) for c in COLUMNS) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def figures(runs: list[Run], out: Path) -> list[Path]:
    written = []
    fig = plots.comparison_figure([(r.label, r.traj) for r in runs])
    written.append(out / "fig5_comparison.png")
    fig.savefig(written[-1], dpi=120)
    plots.close(fig)
    for i, r in enumerate(runs, 1):
        case = r.metrics["case"]
        if case not in FIGURE_ARRAYS or not set(FIGURE_ARRAYS[case]) <= set(r.traj):
            continue
        fig = (plots.case3_figure if case == "case3" else plots.case2_figure)(r.traj, r.label)
        written.append(out / f"fig{3 if case == 'case3' else 4}_{case}_{i}.png")
        fig.savefig(written[-1], dpi=120)
        plots.close(fig)
    return written


SWEEP_METRICS = ("sum_abs_e", "max_abs_e_after_first_period", "rms_e")


def swept_keys(runs: list[Run]) -> list[str]:
    """The overrides whose value differs between the runs."""
    keys = sorted({k for r in runs for k in r.overrides})
    return [k for k in keys if len({r.overrides.get(k) for r in runs}) > 1]


def sweep_figures(runs: list[Run], out: Path) -> list[Path]:
    """One figure per swept key: each metric against the key's values (stopped runs marked at the top)."""
    written = []
    for key in swept_keys(runs):
        values = [r.overrides.get(key) for r in runs]
        series = {m: [r.metrics.get(m) for r in runs] for m in SWEEP_METRICS}
        fig = plots.sweep_figure(key, values, series)
        written.append(out / f"sweep_{key.replace('/', '_')}.png")
        fig.savefig(written[-1], dpi=110)
        plots.close(fig)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("folders", nargs="+", help="multirun or run folders")
    ap.add_argument("--out", default=None, help="where to write (default: the first folder)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        if not all(f.strip() for f in args.folders) or (args.out is not None and not args.out.strip()):
            raise FileNotFoundError("an empty folder name; give the run or multirun folders (and --out DIR)")
        runs = find_runs([Path(f) for f in args.folders])
        out = Path(args.out if args.out is not None else args.folders[0])
        artifacts.check_creatable(out)
    except (FileNotFoundError, PermissionError) as exc:
        log.error("compare: %s", exc)
        return 2
    rows = table(runs)
    md = markdown(rows)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "comparison.md").write_text(md)
        with open(out / "comparison.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows(rows)
        figs = figures(runs, out) + sweep_figures(runs, out)
    except OSError as exc:  # a full disk
        log.error("compare: cannot write in %s (%s)", out.resolve(), exc.strerror or exc)
        return 2
    sys.stdout.write(md)
    log.info("wrote %s, %s and %d figures in %s", "comparison.md", "comparison.csv", len(figs), out.resolve())
    return 0


if __name__ == "__main__":
    sys.exit(main())
