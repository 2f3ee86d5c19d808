"""The one matplotlib set-up of every figure the product draws: backend, style, fonts, saving.

The paper's figures (:mod:`dualarm_sim.drawing.figures`), a study's (:mod:`dualarm_sim.experiments.study.plots`),
the animation (:mod:`dualarm_sim.drawing.animation`), the replay's plot and, through them, ``analyze``
and ``run_all`` draw on a :func:`figure`: a :class:`matplotlib.figure.Figure` with its own
Agg canvas, made without ``pyplot``, so that drawing never switches a user's backend,
never opens a window and leaves no figure behind in pyplot's registry. The house style
(:data:`STYLE`: DejaVu Sans, which matplotlib ships, so text measures the same on every
machine; font sizes; grid) holds while a figure is built (:func:`styled`) and whenever it
is drawn, so a figure saved later looks the same. :func:`save` writes it. What sits under
the plots, one legend and a caption line wrapped to the width, is :func:`footer`'s.

Needs matplotlib (the ``plot`` extra): importing this module imports it.
"""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: The house style: rcParams while a figure is built and drawn.
STYLE = {
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 7,
    "figure.titlesize": 11,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.formatter.useoffset": False,   # an offset label ("1e-5", "+5") is read as a value
    "image.cmap": "viridis",
}
#: Resolution of every saved figure (dots per inch); a figure is laid out at the same.
DPI = 110
#: Font size of captions and of what a figure notes about itself (points).
SMALL = 7


class HouseFigure(Figure):
    """A figure that draws in the house style, whenever and wherever it is drawn."""

    def draw(self, renderer):
        with matplotlib.rc_context(STYLE):
            super().draw(renderer)


def styled(draw):
    """Decorate a function that builds figures: it runs in the house style."""
    @functools.wraps(draw)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return draw(*args, **kwargs)
    return wrapper


@styled
def figure(figsize: tuple[float, float], dpi: float = DPI) -> HouseFigure:
    """A new figure of ``figsize`` inches on an Agg canvas of its own, in the house style."""
    fig = HouseFigure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def save(fig, path: str | Path, dpi: float = DPI) -> Path:
    """Write ``fig`` to ``path`` (the format from its suffix) at ``dpi``; return the path."""
    path = Path(path)
    fig.savefig(path, dpi=dpi, facecolor="white")
    return path


def fit_width(text, width_px: float, renderer, min_size: float = 6.0) -> None:
    """Make the text artist ``text`` fit ``width_px``: first by a smaller font (down to
    ``min_size`` points), then by breaking lines between words, each line measured."""
    while text.get_window_extent(renderer).width > width_px and text.get_fontsize() > min_size:
        text.set_fontsize(max(min_size, text.get_fontsize() - 0.5))
    if text.get_window_extent(renderer).width <= width_px:
        return
    lines, line = [], ""
    for word in text.get_text().split():
        text.set_text(f"{line} {word}".strip())
        if line and text.get_window_extent(renderer).width > width_px:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    text.set_text("\n".join(lines + [line]))


@styled
def footer(fig, handles, labels, caption: str, top: float = 1.0) -> None:
    """Under the plots: one legend (``handles``, ``labels``; the most columns that fit) and
    below it the ``caption``, wrapped to the figure's width; the axes are laid out above
    both (``tight_layout``, up to ``top``, a fraction of the height)."""
    renderer = fig.canvas.get_renderer()
    width = fig.bbox.width
    pad = 4.0 / fig.bbox.height * fig.dpi / 72.0   # 4 points, as a fraction of the height
    bottom = pad
    if caption:
        text = fig.text(0.01, bottom, caption, fontsize=SMALL, ha="left", va="bottom")
        fit_width(text, 0.98 * width, renderer)
        bottom += text.get_window_extent(renderer).height / fig.bbox.height + pad
    if handles:
        for ncol in range(min(len(handles), 4), 0, -1):
            legend = fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, bottom), ncol=ncol,
                                frameon=False, fontsize=SMALL)
            if legend.get_window_extent(renderer).width <= 0.98 * width or ncol == 1:
                break
            legend.remove()
        bottom += legend.get_window_extent(renderer).height / fig.bbox.height + pad
    fig.tight_layout(rect=(0.0, bottom, 1.0, top))


def legend_entries(axes) -> tuple[list, list]:
    """The legend entries of ``axes``, each label once, in the order first met."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    return handles, labels
