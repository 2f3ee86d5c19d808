"""An animation of the cell: the one drawing of :mod:`dualarm_sim.drawing.scene`, frame by frame.

``analyze BAG --animate`` draws a recorded run with it, ``reproduce --animate`` the
proposed controller and the baseline side by side; both call :func:`animate` with scenes
made by :func:`dualarm_sim.drawing.scene.scene_at`. GIF by default (Pillow, which matplotlib
brings); MP4 where matplotlib finds an ffmpeg encoder.

Each frame: the arms (links, joints, bases), the object as a box with its grasp points, the
force each arm applies as an arrow at its grasp point and F_Id as a fainter one, the
reference path and x_d; above each panel its title and a line with the time and the
tracking and internal-force errors; under the panels one legend and the caption, wrapped to
the width (:func:`dualarm_sim.drawing.plotting.footer`). Drawn in the one matplotlib set-up
(:mod:`dualarm_sim.drawing.plotting`), at its resolution: a panel is 5.6 x 4.3 in, 616 x 473 px.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dualarm_sim.drawing.plotting import DPI, figure, footer, legend_entries, styled
from dualarm_sim.drawing.scene import arrow

#: At most this many frames: a 30 s run at 10 frames/s of plant time is 300.
MAX_FRAMES = 300
ARM_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
#: Size of one panel of an animation (inches; width, height, the footer included).
PANEL_SIZE = (5.6, 4.3)


def frame_indices(n: int, dt: float, fps_plant: float = 10.0, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Which of ``n`` samples ``dt`` apart to draw: ``fps_plant`` per second of plant time,
    thinned further to at most ``max_frames``.

    >>> frame_indices(30001, 0.001).size, frame_indices(30001, 0.001)[:3].tolist()
    (300, [0, 100, 200])
    """
    if n <= 0:
        return np.zeros(0, dtype=int)
    step = max(1, int(round(1.0 / (fps_plant * dt))))
    idx = np.arange(0, n, step)
    if idx.size > max_frames:
        idx = idx[np.linspace(0, idx.size - 1, max_frames).round().astype(int)]
    return idx


def _limits(panels, box):
    pts = []
    for _, scenes in panels:
        for s in (scenes[0], scenes[-1]):
            pts += [s.bases, s.elbows, s.tips, s.object_xy[None, :]]
        pts += [np.array([s.elbows for s in scenes]).reshape(-1, 2)]
    p = np.vstack(pts)
    lo, hi = p.min(axis=0) - 0.25 - max(box), p.max(axis=0) + 0.25 + max(box)
    return lo, hi


class _Panel:
    """The artists of one panel, created once and moved each frame."""

    def __init__(self, ax, title, scene, box, path, lo, hi):
        import matplotlib.patches as mpatches

        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        self.ax, self.title = ax, title
        ax.set_title(f"{title}\n{caption_of(scene)}")
        if path is not None:
            ax.plot(path[:, 0], path[:, 1], color="0.6", lw=1, ls="--", label="reference path")
        ax.plot(scene.bases[:, 0], scene.bases[:, 1], "s", color="0.3", ms=8)
        self.links = [ax.plot([], [], "-o", color=ARM_COLOURS[i % 6], lw=3, ms=5, label=f"arm {i + 1}")[0]
                      for i in range(scene.k)]
        self.box = mpatches.Rectangle((0, 0), box[0], box[1], fc="0.75", ec="0.3", alpha=0.8, zorder=3)
        self.size = box
        ax.add_patch(self.box)
        self.grasps = ax.plot([], [], "k.", ms=8, zorder=4)[0]
        self.x_d = ax.plot([], [], "x", color="#c00", ms=9, mew=2, zorder=5, label="x_d")[0]
        self.forces = [ax.annotate("", (0, 0), (0, 0), arrowprops=dict(arrowstyle="->", color=ARM_COLOURS[i % 6],
                                                                         lw=2), zorder=6) for i in range(scene.k)]
        self.F_Id = [ax.annotate("", (0, 0), (0, 0), arrowprops=dict(arrowstyle="->", color=ARM_COLOURS[i % 6],
                                                                       lw=2, alpha=0.35), zorder=6)
                     for i in range(scene.k)]

    def update(self, s, caption: str):
        for i, line in enumerate(self.links):
            line.set_data([s.bases[i, 0], s.elbows[i, 0], s.tips[i, 0]], [s.bases[i, 1], s.elbows[i, 1], s.tips[i, 1]])
        self.box.set_xy((s.object_xy[0] - self.size[0] / 2, s.object_xy[1] - self.size[1] / 2))
        self.grasps.set_data(s.grasps[:, 0], s.grasps[:, 1])
        self.x_d.set_data(([s.x_d[0]], [s.x_d[1]]) if s.x_d is not None else ([], []))
        for arrows, forces in ((self.forces, s.forces), (self.F_Id, s.F_Id)):
            for i, a in enumerate(arrows):
                if forces is None:
                    a.set_visible(False)
                    continue
                start, end = arrow(s.grasps[i], forces[i])
                a.xy, a.xyann = tuple(end), tuple(start)
                a.set_visible(True)
        self.ax.title.set_text(f"{self.title}\n{caption}")   # set_title would take the rcParams of the moment


def caption_of(s) -> str:
    """``t``, |x - x_d| and max |F_I - F_Id| of a scene (the last from ``extras`` if given)."""
    text = f"t = {s.t:6.2f} s"
    if s.x_d is not None:
        text += f"   |e| = {np.hypot(*(s.object_xy - s.x_d)) * 1e3:7.3f} mm"
    if "e_FI" in s.extras:
        text += f"   max|e_FI| = {s.extras['e_FI']:6.3f} N"
    return text


@styled
def animation_figure(panels, box, path=None, caption: str = ""):
    """The figure of :func:`animate` and the function that draws frame ``j`` on it
    (``(fig, frame)``); frame 0 is drawn."""
    n = len(panels[0][1])
    if n == 0 or any(len(sc) != n for _, sc in panels):
        raise ValueError(f"animate: every panel needs the same number of scenes (> 0); got "
                         f"{[len(sc) for _, sc in panels]}")
    lo, hi = _limits(panels, box)
    fig = figure((PANEL_SIZE[0] * len(panels), PANEL_SIZE[1]))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    drawn = [_Panel(ax, title, scenes[0], box, path, lo, hi) for ax, (title, scenes) in zip(axes, panels)]

    def frame(j):
        for p, (_, scenes) in zip(drawn, panels):
            p.update(scenes[j], caption_of(scenes[j]))
        return []

    frame(0)
    footer(fig, *legend_entries(axes[:1]), caption)
    return fig, frame


@styled
def animate(panels, box, out, path=None, fps: int = 20, suptitle: str = "") -> dict:
    """Write the animation of ``panels`` (``[(title, [Scene, ...]), ...]``, same length each)
    to ``out`` (``.gif``, or ``.mp4`` where an ffmpeg writer exists, else a ``.gif`` beside
    it), with the caption ``suptitle`` under the panels. Returns ``{"path", "frames",
    "bytes", "seconds"}``."""
    import time

    import matplotlib.animation as manim

    t0 = time.perf_counter()
    out = Path(out)
    fig, frame = animation_figure(panels, box, path, suptitle)
    n = len(panels[0][1])
    if out.suffix == ".mp4" and not manim.writers.is_available("ffmpeg"):
        out = out.with_suffix(".gif")
    writer = manim.FFMpegWriter(fps=fps) if out.suffix == ".mp4" else manim.PillowWriter(fps=fps)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim = manim.FuncAnimation(fig, frame, frames=n, blit=False)
    anim.save(str(out), writer=writer, dpi=DPI)
    return {"path": str(out), "frames": n, "bytes": out.stat().st_size, "seconds": time.perf_counter() - t0}


def scenes_of_result(res, model, idx) -> list:
    """Scenes of an offline :class:`dualarm_sim.simulation.simulator.SimResult` at sample indices ``idx``."""
    from dualarm_sim.drawing.scene import scene_at

    out = []
    for n in idx:
        s = scene_at(model, [tuple(q) for q in res.q[n]], t=res.t[n], forces=res.F_e[n],
                     F_Id=res.F_Id[n], x_d=res.x_d[n])
        s.extras["e_FI"] = float(np.max(np.abs(res.F_I[n] - res.F_Id[n])))
        out.append(s)
    return out
