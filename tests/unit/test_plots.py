"""Figures: a rendered figure's PNG file holds the pixels and resolution `savefig` writes."""

import numpy as np
from PIL import Image

from narmax_ctrl import plots


def test_a_saved_png_has_the_pixels_and_dpi_of_savefig(tmp_path):
    t = np.linspace(0.0, 0.1, 2000)
    figs = [plots.model_fit_figure(t, np.sin(60 * t), np.sin(60 * t) + 0.01, np.cos(60 * t)) for _ in range(2)]
    try:
        image = plots.render(figs[0], 120)
        plots.save_png(tmp_path / "fast.png", image, 120)
        figs[1].savefig(tmp_path / "ref.png", dpi=120)  # the same figure, drawn by savefig alone
    finally:
        for fig in figs:
            plots.close(fig)
    fast, ref = Image.open(tmp_path / "fast.png"), Image.open(tmp_path / "ref.png")
    assert np.array_equal(np.asarray(fast), image) and np.array_equal(np.asarray(fast), np.asarray(ref))
    assert np.allclose(fast.info["dpi"], ref.info["dpi"]) and fast.info["Software"] == ref.info["Software"]


def test_a_tensorboard_image_has_the_pixels_add_image_writes(tmp_path):
    """`tb.image_summary` (the figure's PNG encoded faster) against `SummaryWriter.add_image`: the same tag,
    size and decoded pixels in the event file."""
    import io

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from torch.utils.tensorboard import SummaryWriter

    from narmax_ctrl import tb

    rgb = np.random.default_rng(0).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    for name, write in (("ours", lambda w: w.file_writer.add_summary(tb.image_summary("figures/x", rgb))),
                        ("ref", lambda w: w.add_image("figures/x", rgb, dataformats="HWC"))):  # fmt: skip
        with SummaryWriter(log_dir=str(tmp_path / name)) as w:
            write(w)
    decoded = []
    for name in ("ours", "ref"):
        acc = EventAccumulator(str(tmp_path / name))
        acc.Reload()
        (event,) = acc.Images("figures/x")
        assert (event.height, event.width) == (60, 80)
        decoded.append(np.asarray(Image.open(io.BytesIO(event.encoded_image_string))))
    assert np.array_equal(decoded[0], rgb) and np.array_equal(decoded[1], rgb)


def _trajectory(t):
    from narmax_ctrl.closed_loop import Trajectory

    n = len(t)
    return Trajectory(t=t, r=10 * np.sin(60 * t), y=10 * np.sin(60 * t) + 0.01, u=0.3 * np.sin(60 * t),
                      u_raw=0.3 * np.sin(60 * t), x=np.zeros((n, 2)), signals=np.zeros((n, 0)), state_names=("a", "b"),
                      signal_names=(), n_valid=n)  # fmt: skip


def _case3_signals(t):
    names = ("ctrl_W_P_sum", "ctrl_W_C_sum", "ctrl_yhat", "ctrl_u_X", "ctrl_s", "u", "ctrl_dist_C")
    return {"t": t, "r": 10 * np.sin(60 * t), "y": 10 * np.sin(60 * t) + 1e-3} | {k: np.cos(60 * t) for k in names}


def _text_boxes(fig):
    """Every visible label, title and tick label of `fig`, drawn: `(axes index, kind, bbox in pixels)`."""
    renderer = fig.canvas.get_renderer()
    boxes = []
    for i, ax in enumerate(fig.axes):
        texts = [("title", ax.title), ("xlabel", ax.xaxis.label), ("ylabel", ax.yaxis.label)]
        (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())  # ticks beyond the limits are not drawn
        texts += [("tick", t) for t in ax.get_xticklabels() if x0 <= t.get_position()[0] <= x1]
        texts += [("tick", t) for t in ax.get_yticklabels() if y0 <= t.get_position()[1] <= y1]
        boxes += [(i, kind, t.get_window_extent(renderer)) for kind, t in texts if t.get_visible() and t.get_text()]
    return boxes


def test_fixed_margins_place_the_panels_in_inches_and_keep_every_label_inside_and_apart():
    """`fix_layout`: the margins and gaps come out in inches whatever the figure's size; on the stage's and
    the runs' figures no label leaves the figure or overlaps another panel's labels or axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from narmax_ctrl.correlation import correlation_figure, correlation_tests
    from narmax_ctrl.figure_layout import Margins

    t = np.linspace(0.0, 0.1, 2000)
    fig = plots.model_fit_figure(t, np.sin(60 * t) * 12, np.sin(60 * t) * 12 + 0.01, np.cos(60 * t) * 12)
    fig.canvas.draw()
    width, height = fig.get_size_inches()
    top, middle = (ax.get_position() for ax in fig.axes[:2])
    m = Margins()
    assert np.isclose(top.x0 * width, m.left) and np.isclose((1 - top.y1) * height, m.top)
    assert np.isclose((top.y0 - middle.y1) * height, m.row_gap)
    rng = np.random.default_rng(0)
    u, e = rng.standard_normal(600), rng.standard_normal(600)
    hist = [{"iteration": i, "best_fitness": 1.0 + i, "min_fitness": 0.5, "max_fitness": 2.0 + i} for i in range(5)]
    figures = [fig, plots.inverse_fit_figure(t, np.sin(t), np.sin(t), "specialized"),
               plots.fitness_figure({"plant model": [], "controller": hist, "other": hist}),
               correlation_figure(correlation_tests(u, e)), plots.response_figure(_trajectory(t), "a run\nstopped"),
               plots.case3_figure(_case3_signals(t), "case3")]  # fmt: skip
    try:
        for f in figures:
            FigureCanvasAgg(f).draw()  # the correlation figure is built without pyplot
            bounds = f.bbox
            boxes = _text_boxes(f)
            for i, kind, box in boxes:
                assert bounds.x0 - 1 <= box.x0 and box.x1 <= bounds.x1 + 1 and bounds.y0 - 1 <= box.y0, (kind, box)
                assert box.y1 <= bounds.y1 + 1, (kind, box)
                for j, ax in enumerate(f.axes):  # a panel's labels stay off every other panel
                    if j != i:
                        assert not box.overlaps(ax.bbox), (kind, i, j)
            labels = [(i, box) for i, kind, box in boxes if kind != "tick"]
            for a, (i, box) in enumerate(labels):
                assert not any(i != j and box.overlaps(other) for j, other in labels[a + 1 :])
    finally:
        for f in figures:
            plots.close(f)
    assert len(figures[2].axes) == 2  # a history-less model has no fitness panel
