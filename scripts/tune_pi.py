"""Tune the practitioner's PI on the simulated plant: a reproducible grid search.

    python scripts/tune_pi.py [--Ts 1e-4] [--duration 1] [--scenario paper]

Every (Kp, Ki) of a log grid runs the full plant on the scenario; the score
is `sum |e_k|` with the max error after the first period as a tie-breaker,
and a run that saturates more than 1 % of the time or diverges is out. Prints
the ranking and the winner (the defaults of `case=pi` come from this search
at Ts = 1e-4 on the paper scenario).
"""

from __future__ import annotations

import argparse
import itertools

from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.controllers import DiscretePI
from narmax_ctrl.metrics import tracking_metrics
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine

SCENARIOS = {"paper": (Sine(12.0, 30.0, 0.0), (-1.0, 1.0)), "physical": (Sine(4.0, 30.0, 12.0), (0.0, 1.0))}


def score(Kp: float, Ki: float, Ts: float, duration: float, scenario: str) -> dict:
    ref, (lo, hi) = SCENARIOS[scenario]
    grid = TimeGrid(Ts, 1e-4, duration)
    traj = run(BuckConverter(grid.sim_dt), DiscretePI(Ts, Kp, Ki, (lo, hi)), ref, grid, lo, hi, 500.0)
    return tracking_metrics(traj, ref.period, lo, hi) | {"Kp": Kp, "Ki": Ki}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--Ts", type=float, default=1e-4)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--scenario", choices=tuple(SCENARIOS), default="paper")
    args = ap.parse_args()
    kps = [0.005, 0.01, 0.02, 0.03, 0.04, 0.06, 0.08]
    kis = [10.0, 20.0, 50.0, 100.0, 200.0, 400.0]
    rows = [score(kp, ki, args.Ts, args.duration, args.scenario) for kp, ki in itertools.product(kps, kis)]
    ok = [r for r in rows if r["sum_abs_e"] is not None and r["u_saturated_fraction"] <= 0.01]
    ok.sort(key=lambda r: (r["sum_abs_e"], r["max_abs_e_after_first_period"]))
    print(f"{'Kp':>6s} {'Ki':>6s} {'sum|e|':>10s} {'max|e|':>8s}")
    for r in ok[:10]:
        print(f"{r['Kp']:6.3f} {r['Ki']:6.0f} {r['sum_abs_e']:10.1f} {r['max_abs_e_after_first_period']:8.4f}")
    print(f"excluded (diverged or saturating): {len(rows) - len(ok)} of {len(rows)}")
    best = ok[0]
    print(f"best: Kp = {best['Kp']}, Ki = {best['Ki']}: sum|e| = {best['sum_abs_e']:.1f}, "
          f"max|e| = {best['max_abs_e_after_first_period']:.4f} V")  # fmt: skip


if __name__ == "__main__":
    main()
