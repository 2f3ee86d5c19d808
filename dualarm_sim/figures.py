"""The paper's Figs. 3-6 from arrays: position tracking, tracking error, internal force.

Each figure says what it shows, so that it can be read on its own:

- axes labelled by body and component (``object, x``; ``arm 1, y``), with units;
- the references drawn: x_d in Fig. 3, the settling band (|e| <= 6 mm, 2 % of the
  paper's 0.3 m amplitude, :func:`dualarm_sim.metrics.settling_time`) and each run's
  settling time in Fig. 4, the desired internal force F_Id in Figs. 5-6;
- the window the metrics cover (t > 1 s, :func:`dualarm_sim.metrics.summarize`) shaded;
- linear axes: a main plot of the whole run and a zoomed inset of the metric window,
  where the steady-state error lives (a symlog axis would turn each zero crossing into
  a cliff);
- robust y-limits (:func:`robust_limits`): a spike of one or two samples does not set
  the range; the axes and the caption say how many samples lie outside it;
- a caption line under the plot: the scenario, the gains, the clock and the period.

Needs the ``plot`` extra (matplotlib); uses the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .metrics import PAPER_AMPLITUDE

#: Start of the window every metric covers (s), as in :func:`dualarm_sim.metrics.summarize`.
METRIC_T0 = 1.0
#: Half-width of the settling band (m), as in :func:`dualarm_sim.metrics.settling_time`.
SETTLING_BAND = 0.02 * PAPER_AMPLITUDE
#: The names of the two planar components.
COMPONENTS = ("x", "y")
#: The controller gains a caption names: symbol and ControllerParams field.
CAPTION_GAINS = (("Λ", "lambda_"), ("k_d", "k_d"), ("w", "w"), ("K_I", "K_I"), ("Γ", "gamma"))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------- what a caption says
def figure_info(scenario, clock: str = "offline simulation", source: str | None = None) -> dict:
    """What the caption of each figure states, from a :class:`~dualarm_sim.params.Scenario`.

    Parameters
    ----------
    scenario : Scenario
    clock : str
        Which clock the run used, e.g. ``"offline simulation"`` or ``"sim clock (ROS graph)"``.
    source : str, optional
        The scenario's name or file as the user gave it.

    Returns
    -------
    dict
        ``scenario``, ``gains`` (symbol -> value), ``clock``, ``dt_s``, ``F_Id`` (2k,).
    """
    c = scenario.controller
    return {"scenario": source or scenario.name, "method": scenario.method,
            "gains": {sym: getattr(c, name) for sym, name in CAPTION_GAINS},
            "clock": clock, "dt_s": scenario.sim.dt, "F_Id": list(scenario.reference.F_Id)}


def caption(info: dict | None, notes: list[str] = ()) -> str:
    """The caption line: scenario, gains, clock, metric window and what was clipped.

    >>> caption({"scenario": "paper", "gains": {"k_d": 50.0, "K_I": 5.0},
    ...          "clock": "offline simulation", "dt_s": 0.001}, ["arm 1, x: 1 sample above"])
    'scenario paper; k_d = 50, K_I = 5; clock: offline simulation, dt 1 ms; shaded: metric \
window t > 1 s; y-range clipped: arm 1, x: 1 sample above'
    """
    info = info or {}
    parts = []
    if info.get("scenario"):
        parts.append(f"scenario {info['scenario']}")
    if info.get("gains"):
        parts.append(", ".join(f"{k} = {v:g}" for k, v in info["gains"].items()))
    if info.get("clock"):
        dt = f", dt {info['dt_s'] * 1e3:g} ms" if info.get("dt_s") else ""
        parts.append(f"clock: {info['clock']}{dt}")
    parts.append(f"shaded: metric window t > {METRIC_T0:g} s")
    if notes:
        parts.append("y-range clipped: " + "; ".join(notes))
    return "; ".join(parts)


# ----------------------------------------------------------------------- robust y-limits
def robust_limits(series, margin: float = 0.08, spike: int = 2) -> tuple[float, float, int, int]:
    """Y-limits that a spike of up to ``spike`` samples does not set.

    The range is the union of two robust ranges over all ``series``: that of each
    series after a running median of ``2 * spike + 1`` samples (which removes any
    excursion of ``spike`` samples or fewer but keeps a transient), and the 0.1-99.9 %
    percentiles (which keep a signal that chatters from sample to sample). Then
    ``margin`` of the span is added on each side.

    Parameters
    ----------
    series : iterable of array_like, each (N,)
    margin : float
        Fraction of the span added below and above.
    spike : int
        The longest excursion (samples) that does not widen the range.

    Returns
    -------
    lo, hi : float
        The limits.
    below, above : int
        How many samples of all series lie outside them.

    Examples
    --------
    >>> y = np.sin(np.linspace(0.0, 6.0, 1000)); y[500] = 40.0
    >>> lo, hi, below, above = robust_limits([y])
    >>> hi < 2.0, below, above
    (True, 0, 1)
    """
    from scipy.ndimage import median_filter

    data = [np.asarray(s, dtype=float).ravel() for s in series]
    data = [d[np.isfinite(d)] for d in data]
    data = [d for d in data if d.size]
    if not data:
        return -1.0, 1.0, 0, 0
    lo, hi = np.inf, -np.inf
    for d in data:
        smooth = median_filter(d, size=2 * spike + 1, mode="nearest") if d.size > 2 * spike else d
        lo = min(lo, smooth.min(), np.percentile(d, 0.1))
        hi = max(hi, smooth.max(), np.percentile(d, 99.9))
    span = hi - lo
    if span <= 0.0:
        span = max(abs(hi), 1e-12)
    lo, hi = lo - margin * span, hi + margin * span
    below = sum(int(np.count_nonzero(d < lo)) for d in data)
    above = sum(int(np.count_nonzero(d > hi)) for d in data)
    return float(lo), float(hi), below, above


def _clip_note(below: int, above: int) -> str:
    """``1 sample above``, ``3 samples below, 1 sample above``, or ''."""
    parts = [f"{n} sample{'s' if n != 1 else ''} {where}" for n, where in ((below, "below"), (above, "above")) if n]
    return ", ".join(parts)


def _set_robust_ylim(ax, series, name: str, notes: list[str]) -> None:
    """Robust y-limits on ``ax``; a note on the axes and in ``notes`` if samples are outside."""
    lo, hi, below, above = robust_limits(series)
    ax.set_ylim(lo, hi)
    note = _clip_note(below, above)
    if note:
        ax.text(0.01, 0.03, f"y-range clipped: {note}", transform=ax.transAxes, fontsize=7,
                color="0.3", ha="left", va="bottom")
        notes.append(f"{name}: {note}")


# ----------------------------------------------------------------------- shared decorations
def _window(t: np.ndarray) -> np.ndarray:
    return np.asarray(t) >= METRIC_T0 - 1e-9


def _shade_window(ax, t_end: float) -> None:
    """The metric window t > 1 s, shaded (one legend entry)."""
    if t_end > METRIC_T0:
        ax.axvspan(METRIC_T0, t_end, color="tab:green", alpha=0.07, lw=0,
                   label=f"metric window t > {METRIC_T0:g} s")


def _inset(ax, label: str = "zoom: t > 1 s"):
    """A zoomed inset in the upper right of ``ax``."""
    sub = ax.inset_axes([0.56, 0.5, 0.42, 0.4])
    sub.tick_params(labelsize=6)
    sub.grid(alpha=0.3)
    sub.set_title(label, fontsize=7, pad=2)
    return sub


def _finish(fig, axes, title: str, info: dict | None, notes: list[str]) -> None:
    """Title, one legend under the plots (the upper axes' entries), the caption line last."""
    fig.suptitle(title)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.03), ncol=3,
               fontsize=7, frameon=False)
    fig.text(0.01, 0.005, caption(info, notes), fontsize=7, ha="left", va="bottom", wrap=True)
    fig.tight_layout(rect=(0, 0.1, 1, 1))


def _t_end(runs: dict) -> float:
    return max(float(r.t[-1]) for r in runs.values() if r.size)


# ----------------------------------------------------------------------- the figures
def tracking_figure(runs: dict, info: dict | None = None):
    """Fig. 3: the object's position x against the reference x_d, per component."""
    plt = _plt()
    first = next(iter(runs.values()))
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    notes: list[str] = []
    for j, ax in enumerate(axes):
        _shade_window(ax, _t_end(runs))
        ax.plot(first.t, first.x_d[:, j], "k--", lw=1.2, label="x_d (desired)")
        for label, r in runs.items():
            ax.plot(r.t, r.x[:, j], lw=1.0, label=label)
        name = f"object, {COMPONENTS[j]}"
        ax.set_ylabel(f"{name} (m)")
        _set_robust_ylim(ax, [first.x_d[:, j]] + [r.x[:, j] for r in runs.values()], name, notes)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    _finish(fig, axes, "Fig. 3: object position x and reference x_d", info, notes)
    return fig


def error_figure(runs: dict, info: dict | None = None):
    """Fig. 4: tracking error e = x - x_d, linear, settling band, inset of t > 1 s."""
    from .metrics import settling_time

    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    notes: list[str] = []
    for j, ax in enumerate(axes):
        _shade_window(ax, _t_end(runs))
        ax.axhspan(-SETTLING_BAND, SETTLING_BAND, color="0.5", alpha=0.2, lw=0,
                   label=f"settling band ±{SETTLING_BAND * 1e3:g} mm")
        sub = _inset(ax)
        name = f"object, {COMPONENTS[j]}"
        main, zoom = [], []
        for label, r in runs.items():
            e = r.e[:, j]
            (line,) = ax.plot(r.t, e, lw=1.0, label=label)
            ts = settling_time(r.t, e[:, None])[0]
            ax.axvline(ts, color=line.get_color(), ls=":", lw=1.0, label=f"{label} settled at {ts:.2f} s")
            w = _window(r.t)
            sub.plot(r.t[w], e[w], lw=0.8, color=line.get_color())
            main.append(e)
            zoom.append(e[w])
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"{name} error (m)")
        _set_robust_ylim(ax, main, name, notes)
        _set_robust_ylim(sub, zoom, f"{name} (zoom)", notes)
        lo, hi = sub.get_ylim()
        if -SETTLING_BAND > lo or SETTLING_BAND < hi:      # a band edge is in view: draw it
            sub.axhspan(-SETTLING_BAND, SETTLING_BAND, color="0.5", alpha=0.2, lw=0)
        else:
            sub.set_title("zoom: t > 1 s, all within the settling band", fontsize=7, pad=2)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    _finish(fig, axes, "Fig. 4: position tracking error e = x - x_d", info, notes)
    return fig


def internal_force_figure(runs: dict, arm: int, info: dict | None = None):
    """Fig. 5 (arm 1) or 6 (arm 2): internal force F_I of arm ``arm`` (0-based) and F_Id.

    ``F_Id`` comes from each run's arrays (key ``F_Id``, (N, 2k)), else from
    ``info["F_Id"]``; without either, the figure shows e_FI = F_I - F_Id against 0.
    """
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    notes: list[str] = []
    for j, ax in enumerate(axes):
        c = 2 * arm + j
        _shade_window(ax, _t_end(runs))
        sub = _inset(ax)
        name = f"arm {arm + 1}, {COMPONENTS[j]}"
        main, zoom, error_only = [], [], False
        first = next(iter(runs))
        sub.set_title(f"zoom: {first}, t > 1 s", fontsize=7, pad=2)
        for label, r in runs.items():
            F_Id = _desired_force(r, info, c)
            error_only = F_Id is None
            ref = np.zeros_like(r.t, dtype=float) if error_only else F_Id
            value = np.asarray(r.e_FI)[:, c] + ref
            (line,) = ax.plot(r.t, value, lw=1.0, label=label)
            w = _window(r.t)
            if label == first:      # the others' errors would set the zoom's scale
                sub.plot(r.t[w], value[w], lw=0.8, color=line.get_color())
                zoom += [value[w]]
            main += [value, ref]
        r0 = next(iter(runs.values()))
        ref_label = "e_FI = 0 (F_I = F_Id)" if error_only else "F_Id (desired)"
        ax.plot(r0.t, main[1], "k--", lw=1.2, label=ref_label, gid="F_Id")
        w0 = _window(r0.t)
        sub.plot(r0.t[w0], main[1][w0], "k--", lw=1.0, gid="F_Id")
        ax.set_ylabel(f"{name}: {'e_FI' if error_only else 'F_I'} (N)")
        _set_robust_ylim(ax, main, name, notes)
        _set_robust_ylim(sub, zoom + [main[1][w0]], f"{name} (zoom)", notes)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    what = "error e_FI = F_I - F_Id" if error_only else "F_I and its reference F_Id"
    _finish(fig, axes, f"Fig. {5 + arm}: internal force of arm {arm + 1}, {what}", info, notes)
    return fig


def _desired_force(run, info: dict | None, c: int):
    """F_Id component ``c`` over the run's ticks, or None if neither source has it."""
    if run.F_Id is not None:
        return np.asarray(run.F_Id, dtype=float)[:, c]
    if info and info.get("F_Id") is not None:
        return np.full(run.size, float(info["F_Id"][c]))
    return None


def paper_figures(runs: dict, out_dir: str | Path, info: dict | None = None) -> list[Path]:
    """Write fig3..fig6 PNGs comparing runs.

    Parameters
    ----------
    runs : dict label -> :class:`~dualarm_sim.run_arrays.RunArrays`, with ``x`` and ``x_d``
        (and, optionally, ``F_Id``)
    out_dir : path
    info : dict, optional
        What the captions state (:func:`figure_info`): scenario, gains, clock, period,
        and F_Id when the runs do not carry it.

    Returns
    -------
    list of Path
        The files written.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [_save(tracking_figure(runs, info), out / "fig3_position_tracking.png", plt),
             _save(error_figure(runs, info), out / "fig4_tracking_error.png", plt)]
    k = next(iter(runs.values())).k
    for i in range(min(k, 2)):
        files.append(_save(internal_force_figure(runs, i, info),
                           out / f"fig{5 + i}_internal_force_error_arm{i + 1}.png", plt))
    return files


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
