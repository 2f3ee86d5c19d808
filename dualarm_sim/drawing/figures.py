"""The paper's Figs. 3-6 from arrays: position tracking, tracking error, internal force.

Each figure says what it shows, so that it can be read on its own:

- axes labelled by body and component (``object, x``; ``arm 1, y``), with units;
- the references drawn: x_d in Fig. 3, the settling band (|e| <= 6 mm, 2 % of the
  paper's 0.3 m amplitude, :func:`dualarm_sim.analysis.metrics.settling_time`) and each run's
  settling time in Fig. 4, the desired internal force F_Id in Figs. 5-6;
- the window the metrics cover (t > 1 s, :func:`dualarm_sim.analysis.metrics.summarize`) shaded;
- linear axes: a main plot of the whole run and, beside it, a zoom of the metric window,
  where the steady-state error lives, in a unit that suits its range (a symlog axis would
  turn each zero crossing into a cliff); no inset, so nothing covers the data;
- in Fig. 4, |e| on a log axis as well: a 2e-5 m steady-state error beside the 0.1 m
  transient;
- one figure per arm for Figs. 5-6, whatever the number of arms (arm 3 is ``fig7``);
- robust y-limits (:func:`robust_limits`): a spike of one or two samples does not set
  the range; the axes' title and the caption say how many samples lie outside it;
- one legend and a caption line under the plots: the scenario, the gains, the clock and the
  period (:func:`dualarm_sim.drawing.plotting.footer`).

Drawn in the one matplotlib set-up, :mod:`dualarm_sim.drawing.plotting` (the ``plot`` extra).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dualarm_sim.analysis.metrics import PAPER_AMPLITUDE, settling_time
from dualarm_sim.drawing.plotting import SMALL, figure, footer, legend_entries, save, styled

#: Start of the window every metric covers (s), as in :func:`dualarm_sim.analysis.metrics.summarize`.
METRIC_T0 = 1.0
#: Half-width of the settling band (m), as in :func:`dualarm_sim.analysis.metrics.settling_time`.
SETTLING_BAND = 0.02 * PAPER_AMPLITUDE
#: The names of the two planar components.
COMPONENTS = ("x", "y")
#: The controller gains a caption names: symbol and ControllerParams field.
CAPTION_GAINS = (("Λ", "lambda_"), ("k_d", "k_d"), ("w", "w"), ("K_I", "K_I"), ("Γ", "gamma"))
#: Units a zoom of a tracking error is drawn in: (largest |value| it suits, scale, name).
ERROR_UNITS = ((2e-3, 1e6, "µm"), (2.0, 1e3, "mm"), (float("inf"), 1.0, "m"))


# ----------------------------------------------------------------------- what a caption says
def figure_info(scenario, clock: str = "offline simulation", source: str | None = None) -> dict:
    """What the caption of each figure states, from a :class:`~dualarm_sim.params.scenario.Scenario`.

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
    if info.get("run"):   # what was analysed: a recording's or a run directory's name
        parts.append(f"run {info['run']}")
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


def _set_robust_ylim(ax, series, name: str, notes: list[str], title: str = "", log: bool = False) -> None:
    """Robust y-limits on ``ax`` (of log10 of the series with ``log``); the axes' title is
    ``title`` and, if samples are outside, a second line that says so, also in ``notes``."""
    if log:
        series = [np.log10(a[a > 0]) for a in (np.abs(np.asarray(s, dtype=float)) for s in series)]
        lo, hi, below, above = robust_limits(series, margin=0.03)
        ax.set_ylim(10.0 ** lo, 10.0 ** hi)
    else:
        lo, hi, below, above = robust_limits(series)
        ax.set_ylim(lo, hi)
    note = _clip_note(below, above)
    if note:
        notes.append(f"{name}: {note}")
    lines = [line for line in (title, f"y-range clipped: {note}" if note else "") if line]
    if lines:
        ax.set_title("\n".join(lines), fontsize=SMALL + 1)


# ----------------------------------------------------------------------- shared decorations
def _window(t: np.ndarray) -> np.ndarray:
    return np.asarray(t) >= METRIC_T0 - 1e-9


def _shade_window(ax, t_end: float) -> None:
    """The metric window t > 1 s, shaded (one legend entry)."""
    if t_end > METRIC_T0:
        ax.axvspan(METRIC_T0, t_end, color="tab:green", alpha=0.07, lw=0,
                   label=f"metric window t > {METRIC_T0:g} s")


def _t_end(runs: dict) -> float:
    return max(float(r.t[-1]) for r in runs.values() if r.size)


def _panels(rows: int, log_row: bool = False, height: float = 2.4):
    """A figure of ``rows`` rows, each a main plot of the whole run (left, sharing t) and a
    zoom of the metric window beside it; with ``log_row`` a last row across both."""
    fig = figure((10.0, 1.3 + height * (rows + log_row)))
    grid = fig.add_gridspec(rows + log_row, 2, width_ratios=(1.8, 1.0))
    main, zoom = [], []
    for j in range(rows):
        main.append(fig.add_subplot(grid[j, 0], sharex=main[0] if main else None))
        zoom.append(fig.add_subplot(grid[j, 1], sharex=zoom[0] if zoom else None))
    for ax in main[:-1] + zoom[:-1]:
        ax.tick_params(labelbottom=False)
    main[-1].set_xlabel("t (s)")
    zoom[-1].set_xlabel(f"t (s), t > {METRIC_T0:g} s")
    return fig, main, zoom, (fig.add_subplot(grid[rows, :]) if log_row else None)


def _finish(fig, axes, title: str, info: dict | None, notes: list[str]) -> None:
    """Title, one legend under the plots (every axes' entries, once each), the caption last."""
    fig.suptitle(title)
    footer(fig, *legend_entries(axes), caption(info, notes))


def _zoom_title(window: list, what: str) -> str:
    """The title of a zoom of the metric window: ``what`` it shows, or that a run too short
    has no sample in it."""
    if not any(len(w[-1] if isinstance(w, tuple) else w) for w in window):
        return f"zoom: no sample at t > {METRIC_T0:g} s"
    return f"zoom{what}"


def _error_unit(lo: float, hi: float) -> tuple[float, str]:
    """(scale, unit name) of :data:`ERROR_UNITS` for a zoom whose limits are ``lo``, ``hi`` (m)."""
    big = max(abs(lo), abs(hi))
    return next((scale, name) for top, scale, name in ERROR_UNITS if big <= top)


# ----------------------------------------------------------------------- the figures
@styled
def tracking_figure(runs: dict, info: dict | None = None):
    """Fig. 3: the object's position x against the reference x_d, per component."""
    first = next(iter(runs.values()))
    fig = figure((10.0, 6.0))
    axes = fig.subplots(2, 1, sharex=True)
    notes: list[str] = []
    for j, ax in enumerate(axes):
        _shade_window(ax, _t_end(runs))
        ax.plot(first.t, first.x_d[:, j], "k--", lw=1.2, label="x_d (desired)")
        for label, r in runs.items():
            ax.plot(r.t, r.x[:, j], lw=1.0, label=label)
        name = f"object, {COMPONENTS[j]}"
        ax.set_ylabel(f"{name} (m)")
        _set_robust_ylim(ax, [first.x_d[:, j]] + [r.x[:, j] for r in runs.values()], name, notes)
    axes[-1].set_xlabel("t (s)")
    _finish(fig, axes, "Fig. 3: object position x and reference x_d", info, notes)
    return fig


@styled
def error_figure(runs: dict, info: dict | None = None):
    """Fig. 4: tracking error e = x - x_d per component (linear, the settling band, a zoom of
    t > 1 s beside), and |e| on a log axis below."""
    fig, main, zoom, log_ax = _panels(2, log_row=True)
    notes: list[str] = []
    t_end = _t_end(runs)
    colours = {}
    for j, (ax, sub) in enumerate(zip(main, zoom)):
        _shade_window(ax, t_end)
        ax.axhspan(-SETTLING_BAND, SETTLING_BAND, color="0.5", alpha=0.2, lw=0,
                   label=f"settling band ±{SETTLING_BAND * 1e3:g} mm")
        name = f"object, {COMPONENTS[j]}"
        whole, window = [], []
        for label, r in runs.items():
            e = r.e[:, j]
            (line,) = ax.plot(r.t, e, lw=1.0, label=label)
            colours[label] = line.get_color()
            ts = settling_time(r.t, e[:, None])[0]
            if np.isfinite(ts):  # NaN: the run is too short to know it settled
                ax.axvline(ts, color=line.get_color(), ls=":", lw=1.0, label=f"{label}: {COMPONENTS[j]} settled at {ts:.2f} s")
            whole.append(e)
            window.append((r.t[_window(r.t)], e[_window(r.t)]))
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"{name}: e (m)")
        _set_robust_ylim(ax, whole, name, notes)
        # The zoom in a unit that suits its range: tick labels need no offset or exponent.
        lo, hi, *_ = robust_limits([e for _, e in window])
        scale, unit = _error_unit(lo, hi)
        for label, (t, e) in zip(runs, window):
            sub.plot(t, e * scale, lw=0.8, color=colours[label])
        within = all(np.all(np.abs(e) <= SETTLING_BAND) for _, e in window)
        _set_robust_ylim(sub, [e * scale for _, e in window], f"{name} (zoom)", notes,
                         _zoom_title(window, ": all within the settling band" if within else ""))
        lo, hi = sub.get_ylim()
        if -SETTLING_BAND * scale > lo or SETTLING_BAND * scale < hi:   # a band edge is in view
            sub.axhspan(-SETTLING_BAND * scale, SETTLING_BAND * scale, color="0.5", alpha=0.2, lw=0)
        sub.set_ylabel(f"e ({unit})")
    _shade_window(log_ax, t_end)
    norms = []
    for label, r in runs.items():
        norm = np.hypot(*np.asarray(r.e)[:, :2].T)
        log_ax.plot(r.t, norm, lw=1.0, color=colours[label])
        norms.append(norm)
    log_ax.axhline(SETTLING_BAND, color="0.4", ls="--", lw=0.8, label=f"|e| = {SETTLING_BAND * 1e3:g} mm")
    log_ax.set_yscale("log")
    _set_robust_ylim(log_ax, norms, "|e|", notes, log=True)
    log_ax.set_ylabel("|e| = |x - x_d| (m), log")
    log_ax.set_xlabel("t (s)")
    _finish(fig, main + [log_ax], "Fig. 4: position tracking error e = x - x_d", info, notes)
    return fig


@styled
def internal_force_figure(runs: dict, arm: int, info: dict | None = None):
    """Fig. 5 (arm 1), 6 (arm 2), 7 (arm 3) ...: internal force F_I of arm ``arm`` (0-based)
    and F_Id, with a zoom of the first run's over t > 1 s beside.

    ``F_Id`` comes from each run's arrays (key ``F_Id``, (N, 2k)), else from
    ``info["F_Id"]``; without either, the figure shows e_FI = F_I - F_Id against 0.
    """
    fig, main, zoom, _ = _panels(2)
    notes: list[str] = []
    first = next(iter(runs))
    for j, (ax, sub) in enumerate(zip(main, zoom)):
        c = 2 * arm + j
        _shade_window(ax, _t_end(runs))
        name = f"arm {arm + 1}, {COMPONENTS[j]}"
        whole, window, error_only = [], [], False
        for label, r in runs.items():
            F_Id = _desired_force(r, info, c)
            error_only = F_Id is None
            ref = np.zeros_like(r.t, dtype=float) if error_only else F_Id
            value = np.asarray(r.e_FI)[:, c] + ref
            (line,) = ax.plot(r.t, value, lw=1.0, label=label)
            w = _window(r.t)
            if label == first:      # the others' errors would set the zoom's scale
                sub.plot(r.t[w], value[w], lw=0.8, color=line.get_color())
                window += [value[w]]
            whole += [value, ref]
        r0 = next(iter(runs.values()))
        ref_label = "e_FI = 0 (F_I = F_Id)" if error_only else "F_Id (desired)"
        ax.plot(r0.t, whole[1], "k--", lw=1.2, label=ref_label, gid="F_Id")
        w0 = _window(r0.t)
        sub.plot(r0.t[w0], whole[1][w0], "k--", lw=1.0, gid="F_Id")
        quantity = "e_FI" if error_only else "F_I"
        ax.set_ylabel(f"{name}: {quantity} (N)")
        sub.set_ylabel(f"{quantity} (N)")
        _set_robust_ylim(ax, whole, name, notes)
        _set_robust_ylim(sub, window + [whole[1][w0]], f"{name} (zoom)", notes, _zoom_title(window, f": {first}"))
    what = "error e_FI = F_I - F_Id" if error_only else "F_I and its reference F_Id"
    _finish(fig, main, f"Fig. {5 + arm}: internal force of arm {arm + 1}, {what}", info, notes)
    return fig


def _desired_force(run, info: dict | None, c: int):
    """F_Id component ``c`` over the run's ticks, or None if neither source has it."""
    if run.F_Id is not None:
        return np.asarray(run.F_Id, dtype=float)[:, c]
    if info and info.get("F_Id") is not None:
        return np.full(run.size, float(info["F_Id"][c]))
    return None


def figure_files(k: int) -> list[str]:
    """The names :func:`paper_figures` writes for runs of ``k`` arms, in order."""
    return ["fig3_position_tracking.png", "fig4_tracking_error.png"] + \
        [f"fig{5 + i}_internal_force_error_arm{i + 1}.png" for i in range(k)]


def paper_figures(runs: dict, out_dir: str | Path, info: dict | None = None) -> list[Path]:
    """Write Figs. 3-4 and one internal-force figure per arm (PNG) comparing runs.

    Parameters
    ----------
    runs : dict label -> :class:`~dualarm_sim.analysis.run_arrays.RunArrays`, with ``x`` and ``x_d``
        (and, optionally, ``F_Id``)
    out_dir : path
    info : dict, optional
        What the captions state (:func:`figure_info`): scenario, gains, clock, period,
        and F_Id when the runs do not carry it.

    Returns
    -------
    list of Path
        The files written (:func:`figure_files`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    k = next(iter(runs.values())).k
    drawn = [lambda: tracking_figure(runs, info), lambda: error_figure(runs, info)] + \
        [lambda i=i: internal_force_figure(runs, i, info) for i in range(k)]
    return [save(draw(), out / name) for draw, name in zip(drawn, figure_files(k))]
