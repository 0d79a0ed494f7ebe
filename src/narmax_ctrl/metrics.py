"""Tracking metrics on the reporting grid (DESIGN section 1).

The headline is the paper's `sum_k |e_k|` (Fig. 5d) over the reporting
samples in `(0, T]`. RMS and max `|e|` skip the first `settle_s` seconds
(the commands pass the first reference period: the start-up transient; none
where the reference has no period). A run that stopped early reports `None`
for all three: a partial sum would flatter it.
"""

from __future__ import annotations

import math

import numpy as np

from . import arguments as arg
from .closed_loop import Trajectory


def tracking_metrics(traj: Trajectory, settle_s: float | None = None, u_min: float = -1.0,
                     u_max: float = 1.0) -> dict[str, float | int | None]:  # fmt: skip
    """Error and input statistics of a closed-loop run.

    `settle_s`: RMS and max `|e|` are taken after it (the first reference period, `reference.period`, skips
    the start-up); None (a reference without a period, such as a `Step`): over the whole run. `u_min`,
    `u_max`: the input bounds the saturated fraction counts against."""
    arg.instance(traj, "traj", Trajectory, "a Trajectory (what run_closed_loop returns)")
    settle_s = 0.0 if settle_s is None else arg.nonnegative(settle_s, "settle_s")
    u_min, u_max = arg.ordered(u_min, u_max, "u_min", "u_max")
    n = traj.n_valid
    complete = n == traj.t.size and traj.stop_reason is None
    e = traj.r[:n] - traj.y[:n]
    after = traj.t[:n] > settle_s + 1e-12
    u = traj.u[:n]
    at_bound = (u <= u_min) | (u >= u_max)
    out: dict[str, float | int | None] = {
        "sum_abs_e": float(np.sum(np.abs(e))) if complete else None,
        "rms_e": float(np.sqrt(np.mean(e[after] ** 2))) if complete and after.any() else None,
        "max_abs_e_after_first_period": float(np.max(np.abs(e[after]))) if complete and after.any() else None,
        "u_min": float(u.min()) if n else None,
        "u_max": float(u.max()) if n else None,
        "u_saturated_fraction": float(at_bound.mean()) if n else None,
    }
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
