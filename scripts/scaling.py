"""How time grows: the online loop with the number of steps, the rule count M and the output lags; RLO with H.

    python scripts/scaling.py [--out docs/performance_scaling.png] [--json scaling.json]

Random (untrained) models of each size are enough for timing; every point is
the median of five runs, the points of one panel measured in interleaved rounds
(a shared machine's load moves during the run), and each is printed as a ratio
to the panel's first point as well.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from collections.abc import Callable
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from narmax_ctrl import rlo
from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.models import FuzzyController, NarxPlant
from narmax_ctrl.online import AdaptivePredictive, Case3Settings
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine

ROUNDS = 5


def loop(duration: float, M: int = 5, y_lags=(1, 2)) -> Callable[[], float]:
    """One timed run of the Case 3 loop (the Python step) for `duration` seconds: wall seconds of the loop."""
    torch.manual_seed(0)
    model = NarxPlant(y_lags=y_lags).double()
    with torch.no_grad():
        model.hidden.weight.mul_(0.3)
    ctrl = FuzzyController(M=M, generator=torch.Generator().manual_seed(1)).double()
    c3 = AdaptivePredictive(1e-4, model, ctrl, Case3Settings(), (-1.0, 1.0), 0.05, 8.0)
    grid = TimeGrid(1e-4, 1e-4, duration)
    run(BuckConverter(1e-4), c3, Sine(), TimeGrid(1e-4, 1e-4, 0.01), -1.0, 1.0, 1e3)  # the kernels load first
    return lambda: run(BuckConverter(1e-4), c3, Sine(), grid, -1.0, 1.0, 1e3).wall_s


def interleaved(fns: dict[Any, Callable[[], float]], scale: Callable[[Any], float] = lambda k: 1.0) -> dict:
    """Each of `fns` once per round for `ROUNDS` rounds: the median of each, times `scale(key)`."""
    times: dict[Any, list[float]] = {k: [] for k in fns}
    for _ in range(ROUNDS):
        for k, fn in fns.items():
            times[k].append(fn())
    return {k: statistics.median(v) * scale(k) for k, v in times.items()}


class Toy(rlo.Problem):
    """A NarxPlant fit on random data: the cost of RLO's machinery, not of a particular data set."""

    def __init__(self) -> None:
        g = torch.Generator().manual_seed(0)
        self.X, self.Y = torch.randn(4096, 5, generator=g), torch.randn(4096, generator=g)
        self.batches_ = [(self.X[i : i + 256], self.Y[i : i + 256]) for i in range(0, 4096, 256)]

    def make(self, generator: torch.Generator) -> torch.nn.Module:
        torch.manual_seed(int(torch.randint(0, 2**31 - 1, (1,), generator=generator)))
        return NarxPlant()

    def batches(self):
        return self.batches_

    def loss(self, models, batch):
        x, y = batch
        return (models(x) / 24 - y / 24).pow(2).mean(-1)

    def mae(self, models, part):
        return (models(self.X) - self.Y).abs().mean(-1)


def rlo_run(H: int) -> Callable[[], float]:
    """One RLO fit of the toy problem with `H` particles: its seconds."""
    s = dataclasses.replace(rlo.RLOSettings(), particles=H, iterations=3, epochs=2, final_epochs=0)
    problem = Toy()
    return lambda: rlo.train(problem, s).fit_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/performance_scaling.png")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    per_step = 1e6 / 2000  # 0.2 s at 1e-4: seconds -> us per step
    res = {
        "steps": interleaved({int(d / 1e-4): loop(d) for d in (0.125, 0.25, 0.5, 1.0)}),
        "M": interleaved({M: loop(0.2, M=M) for M in (2, 5, 10, 20)}, lambda k: per_step),
        "y_lags": interleaved({n: loop(0.2, y_lags=tuple(range(1, n + 1))) for n in (2, 4, 8)}, lambda k: per_step),
        "H": interleaved({H: rlo_run(H) for H in (1, 5, 10, 20, 40)}),
    }
    for k, v in res.items():
        first = next(iter(v.values()))
        ratios = {a: round(b / first, 3) for a, b in v.items()}
        print(k, {a: round(b, 4) for a, b in v.items()}, "ratio to the first:", ratios)
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.2), layout="constrained")
    titles = [("steps", "loop wall time [s]"), ("M", "us per step"), ("y_lags", "us per step"), ("H", "RLO time [s]")]
    for ax, (key, ylabel) in zip(axes, titles, strict=True):
        x, y = np.array(list(res[key])), np.array(list(res[key].values()))
        ax.plot(x, y, "o-")
        ax.set_xlabel({"steps": "steps", "M": "rules M", "y_lags": "output lags", "H": "particles H"}[key])
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    fig.savefig(args.out, dpi=110)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({k: {str(a): b for a, b in v.items()} for k, v in res.items()}, f, indent=2)


if __name__ == "__main__":
    main()
