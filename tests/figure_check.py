"""What a reader of a figure must be able to see: no label over another, none over the data.

:func:`clashes` renders a matplotlib figure (its own canvas, Agg) and compares the rendered
bounding boxes (``artist.get_window_extent(renderer)``) of every label, that is every
visible text (titles, axis and tick labels, offset texts, annotations, captions), every
legend and every inset axes, with

- every other label: two that overlap by more than :data:`SLACK_PX` in both directions clash;
- the plotted data: every line (its vertices and the segments between them, in display
  coordinates, clipped to its axes) and every scatter point; a label that a segment crosses
  or a point falls in covers the data;
- the figure: a label that reaches past the canvas is cut off.

Shading (``axvspan``), images and grid lines are not data: a label may sit on them. A
legend's own entries and an inset's own texts and lines are the legend's and the inset's.
:func:`check_every_savefig` applies it to every figure a command saves in this process.
"""

from __future__ import annotations

import itertools

import numpy as np

#: Overlap, in display pixels in both directions, below which two boxes only touch.
SLACK_PX = 1.0


def every_axes(fig) -> list:
    """The figure's axes and their insets (``child_axes``, which ``fig.axes`` leaves out)."""
    return list(fig.axes) + [child for ax in fig.axes for child in ax.child_axes]


def _visible(artist) -> bool:
    return artist.get_visible() and (artist.axes is None or artist.axes.get_visible())


def _drawn_tick_labels(ax):
    """The tick labels matplotlib draws: ticks inside the view interval, labels on."""
    for axis in (ax.xaxis, ax.yaxis):
        lo, hi = sorted(axis.get_transform().transform(np.asarray(axis.get_view_interval(), dtype=float)))
        tol = 1e-9 * max(abs(hi - lo), 1.0)
        ticks = axis.get_major_ticks(len(axis.get_majorticklocs()))
        ticks += axis.get_minor_ticks(len(axis.get_minorticklocs()))
        for tick in ticks:   # (the lists hold spare ticks beyond the locations drawn)
            loc = float(axis.get_transform().transform(np.asarray([tick.get_loc()], dtype=float))[0])
            if not (lo - tol <= loc <= hi + tol):
                continue
            for label in (tick.label1, tick.label2):
                if label.get_visible() and label.get_text().strip():
                    yield label


def labels_of(fig, renderer) -> list[tuple[str, object, object]]:
    """``(name, bbox, group)`` of every label of ``fig``. An inset and its texts share the
    inset as their group, a legend is its own; other labels have none."""
    import matplotlib.legend
    import matplotlib.text

    legends = [lg for lg in fig.findobj(matplotlib.legend.Legend) if lg.get_visible()]
    in_legend = {id(t) for lg in legends for t in lg.findobj(matplotlib.text.Text)}
    every_tick = {id(lab) for ax in every_axes(fig) for axis in (ax.xaxis, ax.yaxis)
                  for tick in axis.get_major_ticks() + axis.get_minor_ticks() for lab in (tick.label1, tick.label2)}
    insets = {id(child): child for ax in fig.axes for child in ax.child_axes}

    owner = {}   # a text's axes (an offset text has no .axes); an inset's texts are the inset's
    for ax in every_axes(fig):
        owner.update({id(t): ax for t in ax.findobj(matplotlib.text.Text)})

    def group(ax):
        return insets.get(id(ax))

    out = []
    for t in fig.findobj(matplotlib.text.Text):
        if id(t) in in_legend or id(t) in every_tick or not t.get_text().strip() or not _visible(t):
            continue
        out.append((f"text {t.get_text()[:50]!r}", t.get_window_extent(renderer), group(owner.get(id(t)))))
    for ax in every_axes(fig):
        for label in _drawn_tick_labels(ax):
            if _visible(label):
                out.append((f"tick label {label.get_text()!r}", label.get_window_extent(renderer), group(ax)))
    for lg in legends:
        out.append((f"legend {[t.get_text() for t in lg.get_texts()][:3]}", lg.get_window_extent(renderer), lg))
    for inset in insets.values():
        out.append((f"inset {inset.get_title()!r}", inset.get_tightbbox(renderer), inset))
    return out


def _data_of(fig, renderer) -> list[tuple[object, np.ndarray, bool, object]]:
    """``(axes, display points (N, 2), joined, bbox)`` of every line and scatter of ``fig``:
    ``joined`` when the points are drawn as segments; ``bbox`` the axes' clip box."""
    import matplotlib.collections

    out = []
    for ax in every_axes(fig):
        clip = ax.get_window_extent(renderer)
        for line in ax.get_lines():
            if not line.get_visible():
                continue
            xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
            joined = line.get_linestyle() not in ("None", "none", "", " ")
            out.append((ax, xy, joined, clip))
        for coll in ax.collections:
            if isinstance(coll, matplotlib.collections.PathCollection) and coll.get_visible():
                offsets = np.asarray(coll.get_offsets(), dtype=float)
                if offsets.size:
                    out.append((ax, coll.get_offset_transform().transform(offsets), False, clip))
    return out


def _segments_hit(xy: np.ndarray, x0, y0, x1, y1) -> bool:
    """Whether a polyline (display points) crosses the box (Liang-Barsky, vectorized)."""
    a, b = xy[:-1], xy[1:]
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    if not len(a):
        return False
    d = b - a
    t0, t1 = np.zeros(len(a)), np.ones(len(a))
    for k, lo, hi in ((0, x0, x1), (1, y0, y1)):
        par = d[:, k] == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - a[:, k]) / d[:, k], (hi - a[:, k]) / d[:, k]
        inside = (a[:, k] >= lo) & (a[:, k] <= hi)
        t0 = np.maximum(t0, np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb)))
        t1 = np.minimum(t1, np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb)))
    return bool(np.any(t0 <= t1))


def _points_hit(xy: np.ndarray, x0, y0, x1, y1) -> bool:
    return bool(np.any((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)))


def _shrunk(box, by: float = SLACK_PX):
    return box.x0 + by, box.y0 + by, box.x1 - by, box.y1 - by


def clashes(fig) -> list[str]:
    """Every label of ``fig`` that overlaps another, covers data or leaves the canvas; []
    for a figure a reader can read."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    labels = labels_of(fig, renderer)
    found = []
    page = fig.bbox
    for name, box, _ in labels:
        if min(box.x0 - page.x0, box.y0 - page.y0, page.x1 - box.x1, page.y1 - box.y1) < -SLACK_PX:
            found.append(f"{name} reaches past the figure")
    for (na, a, ga), (nb, b, gb) in itertools.combinations(labels, 2):
        if ga is not None and ga is gb and (na.startswith("inset") or nb.startswith("inset")):
            continue   # an inset's box holds its own texts
        if min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK_PX and min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK_PX:
            found.append(f"{na} overlaps {nb}")
    for ax, xy, joined, clip in _data_of(fig, renderer):
        for name, box, g in labels:
            if name.startswith("inset") and g is ax:
                continue   # an inset's box holds its own lines
            x0, y0, x1, y1 = _shrunk(box)
            x0, y0, x1, y1 = max(x0, clip.x0), max(y0, clip.y0), min(x1, clip.x1), min(y1, clip.y1)
            if x1 <= x0 or y1 <= y0:
                continue
            if _segments_hit(xy, x0, y0, x1, y1) if joined and len(xy) > 1 else _points_hit(xy, x0, y0, x1, y1):
                found.append(f"{name} covers the data of {ax.get_title() or ax.get_ylabel() or 'an axes'!r}")
    return sorted(set(found))


def caption_of(fig) -> str:
    """The footer caption of ``fig`` (the figure-level text under the plots), or ""."""
    texts = [t for t in fig.texts if t.get_visible() and t.get_text().strip()]
    return min(texts, key=lambda t: t.get_position()[1]).get_text() if texts else ""


def check_every_savefig(monkeypatch, caption=(), not_in_caption=()) -> list:
    """From now on, every ``Figure.savefig`` of this process first asserts :func:`clashes` is
    empty (the caption is a label: it may overlap nothing) and, with ``caption`` (phrases),
    that the figure has a footer caption holding each (and none of ``not_in_caption``); returns the list of the paths saved
    (to assert that figures were checked)."""
    import matplotlib.figure

    saved = []
    real = matplotlib.figure.Figure.savefig

    def savefig(fig, fname, *args, **kwargs):
        problems = clashes(fig)
        assert problems == [], f"{fname}: {problems}"
        if caption:
            text = " ".join(caption_of(fig).split())
            missing = [c for c in caption if c not in text]
            assert not missing, f"{fname}: the caption {text!r} lacks {missing}"
            assert not [c for c in not_in_caption if c in text], f"{fname}: the caption {text!r} says {not_in_caption}"
        saved.append(fname)
        return real(fig, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return saved
