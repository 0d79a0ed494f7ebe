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


def model_fit_figure(t, y, one_step, free_run, zoom_s: float = 0.02) -> Figure:
    """The plant model on test data: one-step (28) and free-run (30) against the measured output."""
    fig, (ax_full, ax_zoom, ax_err) = plt.subplots(3, 1, figsize=(8, 8), layout="constrained")
    for ax, sl in ((ax_full, slice(None)), (ax_zoom, t < t[0] + zoom_s)):
        ax.plot(t[sl], y[sl], "k", lw=1, label="measured $y$")
        ax.plot(t[sl], one_step[sl], "--", lw=1, label="one-step (28)")
        ax.plot(t[sl], free_run[sl], ":", lw=1.2, label="free-run (30)")
        ax.set_ylabel("[V]")
        ax.grid(alpha=0.3)
    ax_full.legend(loc="upper right")
    ax_full.set_title("plant model on the test part")
    ax_zoom.set_title(f"first {zoom_s * 1e3:g} ms", fontsize=9)
    ax_err.plot(t, free_run - y, lw=0.8, label="free-run error")
    ax_err.plot(t, one_step - y, lw=0.8, label="one-step error")
    ax_err.set_ylabel("$e_{mod}$ [V]")
    ax_err.set_xlabel("t [s]")
    ax_err.legend(loc="upper right")
    ax_err.grid(alpha=0.3)
    return fig


def inverse_fit_figure(t, u, u_fit, method: str) -> Figure:
    """The inverse controller on the test pairs (29): the recorded `u_k` against `C_F(y_k, ..., u_{k-1}, ...)`."""
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    ax.plot(t, u, "k", lw=0.8, label="recorded $u_k$")
    ax.plot(t, u_fit, lw=0.8, label=f"controller ({method} training)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("$u$")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    return fig


def fitness_figure(histories: dict[str, list[dict[str, float]]]) -> Figure:
    """Best fitness so far and the swarm's range per RLO iteration."""
    fig, axes = plt.subplots(1, len(histories), figsize=(4 * len(histories), 3.2), layout="constrained", squeeze=False)
    for ax, (name, hist) in zip(axes[0], histories.items(), strict=True):
        it = [h["iteration"] for h in hist]
        ax.plot(it, [h["best_fitness"] for h in hist], "o-", label="best so far")
        ax.fill_between(it, [h["min_fitness"] for h in hist], [h["max_fitness"] for h in hist], alpha=0.3,
                        label="swarm range")  # fmt: skip
        ax.set_title(name)
        ax.set_xlabel("PSO iteration")
        ax.set_ylabel("fitness $1/(\\Xi + 0.01)$")
        ax.grid(alpha=0.3)
        ax.legend()
    return fig
