"""Figures (pure functions: data in, matplotlib Figure out)."""

from __future__ import annotations

import matplotlib
import numpy as np

matplotlib.use("Agg")  # headless: figures go to files and TensorBoard

import matplotlib.image
import matplotlib.pyplot as plt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .closed_loop import Trajectory
from .figure_layout import Margins, fix_layout


def response_figure(traj: Trajectory, title: str) -> Figure:
    """Output against reference, tracking error, and the applied input (cf. Figs. 3-5)."""
    n = traj.n_valid
    t = traj.t[:n]
    fig, (ax_y, ax_e, ax_u) = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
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
    # the panels share t: no tick labels between them
    return fix_layout(fig, Margins(top=0.4 + 0.2 * title.count("\n"), row_gap=0.25))


def close(fig: Figure) -> None:
    plt.close(fig)


def render(fig: Figure, dpi: float) -> np.ndarray:
    """`fig` drawn once by Agg at `dpi` (also one built without pyplot): `(height, width, 4)` uint8 RGBA,
    for a PNG file (`save_png`) and TensorBoard alike."""
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    return np.array(canvas.buffer_rgba())


#: zlib level of the PNG files (the pixels are the same at every level; 1 encodes about 3x faster than
#: Pillow's default 6, the file about 10 % larger)
PNG_COMPRESS_LEVEL = 1


def save_png(path, image: np.ndarray, dpi: float) -> None:
    """A `render`ed image as the PNG file `savefig(path, dpi=dpi)` writes (its pixels, dpi and metadata)."""
    matplotlib.image.imsave(path, image, format="png", dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})


def model_fit_figure(t, y, one_step, free_run, zoom_s: float = 0.02) -> Figure:
    """The plant model on test data: one-step (28) and free-run (30) against the measured output."""
    fig, (ax_full, ax_zoom, ax_err) = plt.subplots(3, 1, figsize=(8, 8))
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
    return fix_layout(fig)


def inverse_fit_figure(t, u, u_fit, method: str) -> Figure:
    """The inverse controller on the test pairs (29): the recorded `u_k` against `C_F(y_k, ..., u_{k-1}, ...)`."""
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, u, "k", lw=0.8, label="recorded $u_k$")
    ax.plot(t, u_fit, lw=0.8, label=f"controller ({method} training)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("$u$")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    return fix_layout(fig)


def fitness_figure(histories: dict[str, list[dict[str, float]]]) -> Figure:
    """Best fitness so far and the swarm's range per RLO iteration (a model fitted without a swarm, such as the
    polynomial's least squares, has no history and no panel)."""
    histories = {name: hist for name, hist in histories.items() if hist} or histories
    fig, axes = plt.subplots(1, len(histories), figsize=(4 * len(histories), 3.2), squeeze=False)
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
    return fix_layout(fig)


def comparison_figure(runs: list[tuple[str, dict]], detail: tuple[float, float] = (0.45, 0.55)) -> Figure:
    """Fig. 5: outputs against the reference, a detail view, the error, the running sum of |e|.

    Runs come best first and are drawn last (on top); runs whose error leaves the reference's span
    (unstable, limit cycles) appear in the running sum only, so the others stay readable.
    """
    fig, axes = plt.subplots(4, 1, figsize=(9, 11))
    ax_y, ax_d, ax_e, ax_s = axes
    t0, r0 = runs[0][1]["t"], runs[0][1]["r"]
    span = float(np.ptp(r0)) or 1.0
    ax_y.plot(t0, r0, "k--", lw=1, label="reference")
    sel0 = (t0 >= detail[0]) & (t0 <= detail[1])
    ax_d.plot(t0[sel0], r0[sel0], "k--", lw=1)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    e_lim = 0.0
    for i, (label, tr) in reversed(list(enumerate(runs))):
        t, y, e = tr["t"], tr["y"], tr["r"] - tr["y"]
        ok = np.isfinite(y)
        wild = not ok.all() or np.max(np.abs(e[ok])) > 0.5 * span
        colour = colours[i % len(colours)]
        ax_s.plot(t[ok], np.cumsum(np.abs(e[ok])), lw=1, color=colour, label=label + (" (unstable)" if wild else ""))
        if wild:
            continue
        e_lim = max(e_lim, float(np.max(np.abs(e[t > 0.1 * t[-1]]))))
        ax_y.plot(t[ok], y[ok], lw=0.9, color=colour)
        sel = ok & (t >= detail[0]) & (t <= detail[1])
        ax_d.plot(t[sel], y[sel], lw=0.9, color=colour)
        ax_e.plot(t[ok], e[ok], lw=0.7, color=colour)
    lims = (float(r0.min()) - 0.5 * span, float(r0.max()) + 0.5 * span)
    ax_y.set_ylim(*lims)
    ax_d.set_ylim(*lims)
    if e_lim > 0:
        ax_e.set_ylim(-1.5 * e_lim, 1.5 * e_lim)
    handles, labels = ax_s.get_legend_handles_labels()
    ax_s.legend(handles[::-1], labels[::-1], fontsize=6, loc="lower right")
    ax_y.set_ylabel("$y$ [V]")
    ax_d.set_ylabel("detail [V]")
    ax_e.set_ylabel("$e_k = r_k - y_k$ [V]")
    ax_s.set_ylabel("$\\sum |e_k|$")
    ax_s.set_yscale("log")
    ax_s.set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fix_layout(fig)


def case3_figure(tr: dict, title: str) -> Figure:
    """Fig. 3: sums of W_P and W_C, tracking, model error, u_X, total u; and how far learning took W_C."""
    t = tr["t"]
    fig, axes = plt.subplots(4, 2, figsize=(10, 10), sharex=True)
    e = tr["r"] - tr["y"]
    panels = [
        ("(a) $\\sum W_P$", tr["ctrl_W_P_sum"]),
        ("(b) $\\sum W_C$", tr["ctrl_W_C_sum"]),
        ("(c) $e_k = r_k - y_k$ [V]", e),
        ("(d) $\\hat y_k - y_k$ [V]", tr["ctrl_yhat"] - tr["y"]),
        ("(e) $u_X$", tr["ctrl_u_X"] * tr["ctrl_s"]),
        ("(f) total $u$", tr["u"]),
        ("(g) $|W_C - W_{C,offline}|$", tr.get("ctrl_dist_C", np.zeros_like(t))),
        ("(h) $\\sum |e_k|$", np.cumsum(np.abs(np.nan_to_num(e)))),
    ]
    for ax, (name, v) in zip(axes.ravel(), panels, strict=True):
        ax.plot(t, v, lw=0.8)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    return fix_layout(fig, Margins(row_gap=0.4), suptitle=True)


def case2_figure(tr: dict, title: str) -> Figure:
    """Fig. 4: Case 2's tracking and its adaptive parameters."""
    t = tr["t"]
    fig, (ax_y, ax_p) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax_y.plot(t, tr["r"], "k--", lw=1, label="reference")
    ax_y.plot(t, tr["y"], lw=0.9, label="output")
    ax_y.set_ylabel("[V]")
    ax_y.legend(fontsize=8)
    for name, tex in (("phi", "$\\phi$"), ("a", "$a$"), ("b", "$b$")):
        ax_p.plot(t, tr[f"ctrl_{name}"], lw=0.9, label=tex)
    ax_p.set_xlabel("t [s]")
    ax_p.legend(fontsize=8)
    for ax in (ax_y, ax_p):
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    return fix_layout(fig, Margins(row_gap=0.25), suptitle=True)


def ts_figure(res: dict, radii: dict[str, tuple[np.ndarray, np.ndarray]]) -> Figure:
    """Fig. 1: sum |e_mod| against Ts (log-log) with the two-segment fit, CSP and UBSP; below, the spectral
    radius of each sampled loop against Ts (`radii`: label -> (periods, radii))."""
    fig, (ax, ax_r) = plt.subplots(2, 1, figsize=(7, 8), layout="constrained")
    ok = [r for r in res["grid"] if "mean_abs_emod_test" in r]
    ts = np.array([r["Ts"] for r in ok])
    err = np.array([r["mean_abs_emod_test"] for r in ok])
    ax.loglog(ts, err, "o-", label="mean $|e_{mod}|$ (free run, test part)")
    ax.loglog(ts, [r["sum_abs_emod_test"] for r in ok], "s:", alpha=0.5, label="$\\sum |e_{mod}|$ (the paper's)")
    if "csp" in res:
        x = np.log(ts)
        i = int(np.argmin(np.abs(ts - res["csp"])))
        for (a, b), sl in zip(res["fits"], (slice(0, i + 1), slice(i, None)), strict=True):
            ax.loglog(ts[sl], np.exp(a * x[sl] + b), "--", color="gray")
        ax.axvline(res["csp"], color="tab:red", lw=1, label=f"CSP {res['csp']:.3g} s")
        ax.axvline(res["ubsp"], color="tab:green", lw=1, ls=":", label=f"UBSP {res['ubsp']:.3g} s")
    ax.set_xlabel("$T_s$ [s]")
    ax.set_ylabel("model error [V]")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    for label, (periods, rho) in radii.items():
        ax_r.loglog(periods, rho, label=label)
    ax_r.axhline(1.0, color="k", lw=0.8)
    for name, lim in res["stability_limit"].items():
        if lim:
            ax_r.axvline(lim, lw=0.8, ls=":", color="gray")
            ax_r.text(lim, 1.05, f"{name}: {lim:.2g} s", rotation=90, fontsize=7, va="bottom")
    ax_r.set_xlabel("$T_s$ [s]")
    ax_r.set_ylabel("spectral radius of the sampled loop")
    ax_r.legend()
    ax_r.grid(alpha=0.3, which="both")
    return fig


def sweep_figure(key: str, values: list[str | None], series: dict[str, list[float | None]]) -> Figure:
    """Metrics against one swept key; numeric keys on a (log) axis, others as categories."""
    fig, axes = plt.subplots(1, len(series), figsize=(4 * len(series), 3.2), layout="constrained", squeeze=False)
    try:
        x = np.array([float(v) for v in values])
        numeric = True
    except (TypeError, ValueError):
        cats = sorted({str(v) for v in values})
        x = np.array([cats.index(str(v)) for v in values], dtype=float)
        numeric = False
    for ax, (name, ys) in zip(axes[0], series.items(), strict=True):
        y = np.array([np.nan if v is None else v for v in ys], dtype=float)
        ok = np.isfinite(y)
        ax.scatter(x[ok], y[ok], s=18)
        if (~ok).any():  # runs without the metric (stopped early): marked at the top
            top = np.nanmax(y) * 1.2 if ok.any() else 1.0
            ax.scatter(x[~ok], np.full((~ok).sum(), top), marker="x", color="tab:red", label="stopped")
            ax.legend(fontsize=7)
        if numeric and np.all(x > 0) and x.max() / x.min() > 10:
            ax.set_xscale("log")
        if ok.any() and np.all(y[ok] > 0) and np.nanmax(y) / np.nanmin(y[ok]) > 10:
            ax.set_yscale("log")
        if not numeric:
            ax.set_xticks(range(len(cats)), cats, rotation=30, fontsize=7)
        ax.set_xlabel(key)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    return fig
