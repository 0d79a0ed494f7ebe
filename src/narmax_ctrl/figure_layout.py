"""Fixed figure margins, in inches: a grid of panels laid out without measuring any text.

Matplotlib's constrained layout measures every label to place the panels: on a four-panel figure that is
about 60 % of the time the figure takes to draw. Fixed margins sized for one line of tick labels, an axis
label and a panel title cost nothing; the figures that use them have labels that short.
"""

from __future__ import annotations

from dataclasses import dataclass

from matplotlib.figure import Figure


@dataclass(frozen=True)
class Margins:
    """Space around and between the panels, in inches."""

    left: float = 0.9  # tick labels and the y label
    right: float = 0.2
    top: float = 0.4  # a panel title
    bottom: float = 0.55  # tick labels and the x label
    row_gap: float = 0.65  # the x tick labels of one panel and the title of the next
    col_gap: float = 0.9  # the y tick labels and label of the panel to the right


def fix_layout(fig: Figure, margins: Margins = Margins(), suptitle: bool = False) -> Figure:
    """Place `fig`'s grid of panels with `margins` (and room for a `suptitle` above them); returns `fig`."""
    width, height = fig.get_size_inches()
    rows, cols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry()
    top = margins.top + (0.3 if suptitle else 0.0)
    panel_h = (height - top - margins.bottom - (rows - 1) * margins.row_gap) / rows
    panel_w = (width - margins.left - margins.right - (cols - 1) * margins.col_gap) / cols
    if panel_h <= 0 or panel_w <= 0:
        raise ValueError(f"a {width:g} x {height:g} in figure has no room for {rows} x {cols} panels")
    fig.subplots_adjust(
        left=margins.left / width, right=1.0 - margins.right / width,
        bottom=margins.bottom / height, top=1.0 - top / height,
        hspace=margins.row_gap / panel_h, wspace=margins.col_gap / panel_w,
    )  # fmt: skip
    return fig
