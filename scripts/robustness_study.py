"""Does online learning earn its place, robustly? Case 3 over seeds, a neighbourhood of the defaults and scenarios.

    python scripts/robustness_study.py [--seeds 5] [--jobs 2] [--out outputs/robustness] [OVERRIDE ...]

For each scenario (paper and mismatch over 3 s, physical over 1 s, the paper
scenario with measurement noise `plant.noise_std=0.02` over 3 s), each offline
seed and each point of the neighbourhood of the default Case 3 (every
learning rate x3 and /3, the PI-type gains x2 and /2), one run with the
online stage on and one with `case.adapt=false` (learning-off runs depend on
the gains only, so they are shared between points with the same gains).
Writes `study.json` (every run), `study.md` (per scenario and point: median
and worst `sum|e|` for on and off, the worst max error, how many diverged or
rode the input bounds, on how many seeds learning beat off) and
`study.png`. The first run of a scenario and seed trains its offline stage
into the cache (about 15 s each). Overrides after the options go to every
run (`offline.model.kind=network`: the study of the paper's network stage).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from narmax_ctrl.online import Case3Settings

SCENARIOS = {
    "paper": ["duration=3"],
    "mismatch": ["scenario=mismatch", "duration=3"],
    "physical": ["scenario=physical", "duration=1"],
    "noise": ["plant.noise_std=0.02", "duration=3"],
}
_D = Case3Settings()
DEFAULTS = {"alpha_X": _D.alpha_X, "leak": _D.leak, "Kp_X": _D.Kp_X, "Ki_X": _D.Ki_X}
NEIGHBOURS = {"alpha_X": (1 / 3, 3), "leak": (1 / 3, 3), "Kp_X": (0.5, 2), "Ki_X": (0.5, 2)}
GAINS = ("Kp_X", "Ki_X")
BOUND_RIDING = 0.01  # u_saturated_fraction above this counts as riding the input bounds


def points() -> list[tuple[str, dict[str, float]]]:
    """The default and its neighbours, one key changed at a time."""
    out = [("default", {})]
    for key, factors in NEIGHBOURS.items():
        for f in factors:
            out.append((f"{key} x{f:.3g}", {key: DEFAULTS[key] * f}))
    return out


Job = tuple[str, int, dict[str, float], bool, str, tuple[str, ...]]


def run_one(job: Job) -> dict:
    scenario, seed, change, learn, cache, extra = job
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas
    from narmax_ctrl.experiment import run_online

    overrides = [*SCENARIOS[scenario], f"seed={seed}", f"offline.cache_dir={cache}", "log.progress=false",
                 "log.tensorboard=false", "log.figures=false", f"case.adapt={str(learn).lower()}"]  # fmt: skip
    overrides += [f"case.{k}={v:.6g}" for k, v in change.items()]
    overrides += list(extra)
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("run_online", overrides=overrides))
    with tempfile.TemporaryDirectory() as tmp:
        m = run_online(cfg, Path(tmp))
    return {"scenario": scenario, "seed": seed, "change": change, "learn": learn, "sum_abs_e": m["sum_abs_e"],
            "max_abs_e": m["max_abs_e_after_first_period"], "diverged": m["diverged"],
            "u_saturated_fraction": m["u_saturated_fraction"]}  # fmt: skip


def jobs(seeds: int, cache: str, extra: tuple[str, ...] = ()) -> list[Job]:
    out, seen = [], set()
    for scenario in SCENARIOS:
        for seed in range(seeds):
            for _, change in points():
                out.append((scenario, seed, change, True, cache, extra))
                gains = {k: v for k, v in change.items() if k in GAINS}
                key = (scenario, seed, tuple(sorted(gains.items())))
                if key not in seen:
                    seen.add(key)
                    out.append((scenario, seed, gains, False, cache, extra))
    return out


def rank(v: float | None) -> float:
    return float("inf") if v is None else v


def table(rows: list[dict]) -> tuple[str, dict]:
    lines = ["| scenario | point | on: median / worst sum\\|e\\| | off: median / worst | on: worst max\\|e\\| [V] | "
             "on: diverged / at bounds | off: diverged / at bounds | on beats off |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    summary: dict = {}
    for scenario in SCENARIOS:
        wins = total = 0
        for name, change in points():
            gains = {k: v for k, v in change.items() if k in GAINS}
            on = sorted((r for r in rows if r["scenario"] == scenario and r["learn"] and r["change"] == change),
                        key=lambda r: r["seed"])  # fmt: skip
            off = {r["seed"]: r for r in rows if r["scenario"] == scenario and not r["learn"] and r["change"] == gains}
            if not on:
                continue
            s_on = [rank(r["sum_abs_e"]) for r in on]
            s_off = [rank(off[r["seed"]]["sum_abs_e"]) for r in on]
            beats = sum(a < b for a, b in zip(s_on, s_off, strict=True))
            wins, total = wins + beats, total + len(on)

            def bad(rs: list[dict]) -> str:
                div = sum(bool(r["diverged"]) for r in rs)
                sat = sum((r["u_saturated_fraction"] or 0) > BOUND_RIDING for r in rs)
                return f"{div} / {sat}"

            worst_max = max(rank(r["max_abs_e"]) for r in on)
            lines.append(f"| {scenario} | {name} | {statistics.median(s_on):.4g} / {max(s_on):.4g} | "
                         f"{statistics.median(s_off):.4g} / {max(s_off):.4g} | {worst_max:.3g} | {bad(on)} | "
                         f"{bad([off[r['seed']] for r in on])} | {beats}/{len(on)} |")  # fmt: skip
        summary[scenario] = {"on_beats_off": wins, "runs": total}
    return "\n".join(lines) + "\n", summary


def figure(rows: list[dict], path: Path) -> None:
    fig, axes = plt.subplots(1, len(SCENARIOS), figsize=(4 * len(SCENARIOS), 3.6), sharey=False)
    names = [n for n, _ in points()]
    for ax, scenario in zip(axes, SCENARIOS, strict=True):
        for learn, colour in ((False, "tab:gray"), (True, "tab:blue")):
            for i, (_, change) in enumerate(points()):
                key = change if learn else {k: v for k, v in change.items() if k in GAINS}
                vals = [rank(r["sum_abs_e"]) for r in rows
                        if r["scenario"] == scenario and r["learn"] == learn and r["change"] == key]  # fmt: skip
                label = ("on" if learn else "off") if i == 0 else None
                ax.scatter([i] * len(vals), vals, s=12, color=colour, label=label)
        ax.set_yscale("log")
        ax.set_xticks(range(len(names)), names, rotation=70, fontsize=7)
        ax.set_title(scenario)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("sum |e_k| (every seed)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="outputs/robustness")
    ap.add_argument("--cache", default="outputs/cache")
    ap.add_argument(
        "overrides", nargs="*", help="more run-online overrides for every run, e.g. offline.model.kind=network"
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = jobs(args.seeds, args.cache, tuple(args.overrides))
    # offline stages first, one per scenario and seed, so parallel jobs never train the same one twice
    first = {(j[0], j[1]): j for j in todo}
    with ProcessPoolExecutor(args.jobs) as pool:
        done = list(pool.map(run_one, first.values()))
        rest = [j for j in todo if j not in first.values()]
        done += list(pool.map(run_one, rest))
    (out / "study.json").write_text(json.dumps(done, indent=1))
    text, summary = table(done)
    (out / "study.md").write_text(text)
    figure(done, out / "study.png")
    print(text)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
