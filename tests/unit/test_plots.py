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
