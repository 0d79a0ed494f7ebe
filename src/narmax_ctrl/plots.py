"""Figures (pure functions: data in, matplotlib Figure out)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files and TensorBoard

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from .closed_loop import Trajectory


def response_figure(traj: Trajectory, title: str) -> Figure:
    """Output against reference, tracking error, and the applied input (cf. Figs. 3-5)."""
    n = traj.n_valid
    t = traj.t[:n]
    fig, (ax_y, ax_e, ax_u) = plt.subplots(3, 1, sharex=True, figsize=(8, 7), layout="constrained")
    ax_y.plot(t, traj.r[:n], "k--", lw=1, label="reference $r$")
    ax_y.plot(t, traj.y[:n], lw=1, label="output $y = v_o$")
    ax_y.set_ylabel("[V]")
    ax_y.legend(loc="upper right")
    ax_e.plot(t, traj.r[:n] - traj.y[:n], lw=1, color="tab:red")
    ax_e.set_ylabel("$e = r - y$ [V]")
    ax_u.plot(t, traj.u[:n], lw=1, color="tab:green", label="applied $u$")
    ax_u.set_ylabel("duty ratio $u$")
    ax_u.set_xlabel("t [s]")
    for ax in (ax_y, ax_e, ax_u):
        ax.grid(alpha=0.3)
    if traj.stop_reason:
        title += f"\nstopped: {traj.stop_reason}"
    ax_y.set_title(title, fontsize=10)
    return fig


def close(fig: Figure) -> None:
    plt.close(fig)
