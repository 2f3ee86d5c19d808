"""Figures of merit of a run; each works on plain arrays so recordings can use them too.

>>> import numpy as np
>>> t = np.arange(0, 30, 0.001); e = np.zeros((t.size, 2)); e[:, 0] = 0.5
>>> mse_at_instants(t, e)
[0.25, 0.0]
"""

from __future__ import annotations

import numpy as np

#: The instants at which the paper samples the tracking error for its MSE (sec. 4).
PAPER_INSTANTS = tuple(float(t) for t in range(1, 29, 3))  # 1, 4, ..., 28 s
#: The paper's amplitude; settling uses 2 % of it.
PAPER_AMPLITUDE = 0.3


def percentile(sorted_values, p: float) -> float:
    """The ``p`` quantile (0 <= p <= 1) of values sorted ascending: element ``int(p * n)``
    (the last for p = 1), NaN when there are none.

    One definition for every figure the project reports (the nodes' 1 Hz diagnostics,
    the bench, the analyzer), so a p99 means the same wherever it is printed. Works on a
    list (the nodes use no numpy there) and on an array.

    >>> percentile([1.0, 2.0, 3.0, 4.0], 0.5), percentile([1.0, 2.0, 3.0, 4.0], 0.99)
    (3.0, 4.0)
    >>> percentile([], 0.5)
    nan
    """
    n = len(sorted_values)
    if n == 0:
        return float("nan")
    return float(sorted_values[min(n - 1, int(p * n))])


def distribution(values) -> dict:
    """``p50``, ``p99``, ``p999`` and ``max`` of ``values`` (any order), by :func:`percentile`.

    >>> distribution([3.0, 1.0, 2.0])
    {'p50': 2.0, 'p99': 3.0, 'p999': 3.0, 'max': 3.0}
    """
    v = np.sort(np.asarray(values, dtype=float).ravel())
    return {"p50": percentile(v, 0.5), "p99": percentile(v, 0.99), "p999": percentile(v, 0.999),
            "max": float(v[-1]) if v.size else float("nan")}


def _index_at(t: np.ndarray, when: float) -> int | None:
    i = int(np.searchsorted(t, when - 1e-9))
    return i if i < t.size else None


def mse_at_instants(t, e, instants=PAPER_INSTANTS) -> list[float]:
    """Mean squared tracking error per axis over the samples at ``instants`` (m^2).

    This is the paper's figure of merit (sec. 4): errors at t = 1, 4, ..., 28 s. Instants
    past the end of the run are left out; with none left the result is NaN.
    """
    t = np.asarray(t)
    e = np.asarray(e)
    idx = [i for i in (_index_at(t, w) for w in instants) if i is not None]
    if not idx:
        return [float("nan")] * e.shape[1]
    return [float(v) for v in np.mean(e[idx] ** 2, axis=0)]


def rmse(t, e, t0: float = 1.0) -> list[float]:
    """Root-mean-square tracking error per axis over [t0, T] (m)."""
    t = np.asarray(t)
    m = t >= t0 - 1e-9
    if not m.any():
        return [float("nan")] * np.asarray(e).shape[1]
    return [float(v) for v in np.sqrt(np.mean(np.asarray(e)[m] ** 2, axis=0))]


#: How long |e| must stay inside the settling band after its last exit before a run can
#: say it settled (s); the same hold as :func:`tracking_lost`'s.
SETTLING_HOLD_S = 0.5


def settling_time(t, e, threshold: float = 0.02 * PAPER_AMPLITUDE, hold_s: float = SETTLING_HOLD_S) -> list[float]:
    """Per axis, the last time |e| exceeds ``threshold`` (s); 0 if it never does; NaN when
    the run ends less than ``hold_s`` after that time, too short to know whether the error
    stays inside the band (a 1 ms run "settled at 0" says nothing).

    The default threshold is 2 % of the paper's 0.3 m amplitude (6 mm).

    >>> t = [i * 0.1 for i in range(10)]
    >>> settling_time(t, [(0.01, 0.0)] * 3 + [(0.0, 0.0)] * 7)
    [0.2, 0.0]
    >>> settling_time(t, [(0.01, 0.0)] * 6 + [(0.0, 0.0)] * 4)
    [nan, 0.0]
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.size == 0:  # no tick: nothing settled or not
        return [float("nan")] * (e.shape[1] if e.ndim == 2 else 1)
    out = []
    for col in np.abs(e.reshape(t.size, -1)).T:
        above = np.nonzero(col > threshold)[0]
        ts = float(t[above[-1]]) if above.size else 0.0
        out.append(ts if t[-1] - ts >= hold_s - 1e-9 else float("nan"))
    return out


def tracking_lost(t, e, threshold: float = 0.02 * PAPER_AMPLITUDE, hold_s: float = SETTLING_HOLD_S) -> float | None:
    """The first time |e| (either axis) is back above ``threshold`` after it had settled,
    or None (s). Settled: both axes within ``threshold`` for ``hold_s`` without a break.

    A run that never settles has lost nothing by this rule (its settling time says so).

    >>> t = [i * 0.1 for i in range(30)]
    >>> tracking_lost(t, [(0.01, 0.0)] * 5 + [(0.001, 0.0)] * 20 + [(0.01, 0.0)] * 5)
    2.5
    >>> tracking_lost(t, [(0.01, 0.0)] * 5 + [(0.001, 0.0)] * 25) is None
    True
    """
    t = np.asarray(t, dtype=float)
    big = np.any(np.abs(np.asarray(e, dtype=float).reshape(len(t), -1)) > threshold, axis=1)
    start = None
    for i, above in enumerate(big):
        if above:
            if start is not None and t[i] - start >= hold_s - 1e-9:
                return float(t[i])
            start = None
        elif start is None:
            start = t[i]
    return None


def internal_force_error(t, e_FI, t0: float = 1.0) -> tuple[float, float]:
    """RMS and maximum of |F_I - F_Id| over all components after t0 (N)."""
    t = np.asarray(t)
    m = t >= t0 - 1e-9
    if not m.any():
        return float("nan"), float("nan")
    v = np.asarray(e_FI)[m]
    return float(np.sqrt(np.mean(v ** 2))), float(np.max(np.abs(v)))


def chattering(tau) -> float:
    """Mean |tau(k) - tau(k-1)| per step and joint (N*m): how much the command chatters;
    NaN for fewer than two ticks (no step to difference)."""
    tau = np.asarray(tau, dtype=float)
    if tau.shape[0] < 2 or tau.size == 0:
        return float("nan")
    return float(np.mean(np.abs(np.diff(tau.reshape(len(tau), -1), axis=0))))


def control_effort(tau) -> float:
    """RMS joint torque over the run and all joints (N*m); NaN for a run without a tick."""
    tau = np.asarray(tau)
    return float(np.sqrt(np.mean(tau ** 2))) if tau.size else float("nan")


def summarize(t, e, e_FI, tau, t0: float = 1.0) -> dict:
    """Every metric above, keyed as in ``summary.json``."""
    rms, mx = internal_force_error(t, e_FI, t0)
    return {
        "mse": mse_at_instants(t, e),
        "rmse_m": rmse(t, e, t0),
        "settling_time_s": settling_time(t, e),
        "internal_force_error_rms_N": rms,
        "internal_force_error_max_N": mx,
        "chattering_Nm": chattering(tau),
        "effort_rms_Nm": control_effort(tau),
    }


def summarize_arrays(run, t0: float = 1.0) -> dict:
    """:func:`summarize` of a run's arrays (:class:`~dualarm_sim.analysis.run_arrays.RunArrays`)."""
    return summarize(run.t, run.e, run.e_FI, run.tau, t0)
def why_absent(key: str, duration_s: float) -> str:
    """Why the figure ``key`` of a run of ``duration_s`` seconds is None: the part of a run
    it needs, which a short run does not have.

    >>> why_absent("mse", 0.5)
    'absent: no paper instant (t = 1, 4, ..., 28 s) in a 0.5 s run'
    >>> why_absent("internal_force_error_rms_N", 1.0)
    'absent: no tick from t = 1 s on in a 1 s run'
    """
    if key == "mse_after_1s":
        return f"absent: no paper instant after t = 1 s (t = 4, ..., 28 s) in a {duration_s:g} s run"
    if key.startswith("mse") or key == "error_at_1s_m":
        return f"absent: no paper instant (t = 1, 4, ..., 28 s) in a {duration_s:g} s run"
    if key.startswith("internal_force_error_late"):   # the ticks a late or held command affected
        return f"absent: no late or held tick from t = 1 s on in a {duration_s:g} s run"
    if key.startswith("internal_force_error_in_time"):
        return f"absent: no tick commanded in time from t = 1 s on in a {duration_s:g} s run"
    if key == "rmse_m" or key.startswith("internal_force_error"):
        return f"absent: no tick from t = 1 s on in a {duration_s:g} s run"
    if key == "chattering_Nm":
        return f"absent: fewer than two ticks in a {duration_s:g} s run"
    if key == "settling_time_s" and duration_s > 0:
        return (f"absent: a {duration_s:g} s run does not hold |e| inside the {0.02 * PAPER_AMPLITUDE * 1e3:g} mm band "
                f"for {SETTLING_HOLD_S:g} s after its last exit (or the start): too short to know it stays inside")
    if key in ("settling_time_s", "effort_rms_Nm"):
        return f"absent: no tick in a {duration_s:g} s run"
    return f"absent in a {duration_s:g} s run"


#: The figures a short run may lack, in the order the reports print them.
SHORT_RUN_FIGURES = ("mse", "error_at_1s_m", "mse_after_1s", "rmse_m", "settling_time_s",
                     "internal_force_error_rms_N", "internal_force_error_max_N", "chattering_Nm", "effort_rms_Nm")


def absent_note(runs, duration_s: float) -> str | None:
    """One line saying why the figures of :data:`SHORT_RUN_FIGURES` that a report prints as
    ``-`` are absent from runs that did not diverge, or None when none is.

    >>> absent_note([{"mse": [None, None], "rmse_m": [1e-5, 1e-5], "diverged": False}], 0.5)
    'A `-` of a run that did not diverge: mse absent: no paper instant (t = 1, 4, ..., 28 s) in a 0.5 s run.'
    """
    def none(v):
        return v is None or (isinstance(v, (list, tuple)) and None in v)

    runs = [m for m in runs if not m.get("diverged")]
    keys = [k for k in SHORT_RUN_FIGURES if any(k in m and none(m[k]) for m in runs)]
    if not keys:
        return None
    return "A `-` of a run that did not diverge: " + "; ".join(f"{k} {why_absent(k, duration_s)}" for k in keys) + "."


def figure_text(m: dict, keys, units: str) -> str:
    """Figures ``keys`` of the metrics ``m`` as one report cell (``a, b units``, several keys
    joined by `` / ``), or, when one is None, :func:`why_absent` it.

    >>> figure_text({"mse": [2.4e-10, 2.2e-10]}, ["mse"], "m^2")
    '2.4e-10, 2.2e-10 m^2'
    >>> figure_text({"mse": [None, None], "duration_s": 0.5}, ["mse"], "m^2")
    'absent: no paper instant (t = 1, 4, ..., 28 s) in a 0.5 s run'
    """
    parts = []
    for key in keys:
        v = m.get(key)
        vals = v if isinstance(v, (list, tuple)) else [v]
        if not vals or any(x is None or (isinstance(x, float) and not np.isfinite(x)) for x in vals):
            return why_absent(key, float(m.get("duration_s") or 0.0))
        parts.append(", ".join(f"{x:.3g}" for x in vals))
    return " / ".join(parts) + f" {units}"


def _finite_or_none(v):
    if isinstance(v, list):
        return [_finite_or_none(x) for x in v]
    return v if (not isinstance(v, float) or np.isfinite(v)) else None


def summarize_result(res) -> dict:
    """:func:`summarize` of a :class:`~dualarm_sim.simulation.simulator.SimResult`, plus divergence.

    A run that diverged reports its metrics as None (JSON null): figures of a few
    milliseconds before a blow-up describe nothing. A run on the plant interface adds its
    plant's figures (``result.plant_figures``: the engine, the grasps' violation in m).
    """
    out = summarize(res.t, res.e, res.e_FI, res.tau)
    if res.diverged:
        out = {k: (None if not isinstance(v, list) else [None] * len(v)) for k, v in out.items()}
    out = {k: _finite_or_none(v) for k, v in out.items()}
    out.update({"diverged": bool(res.diverged), "diverged_at_s": res.diverged_at,
                "cause": res.cause, "wall_time_s": res.wall_time,
                "duration_s": float(res.t[-1] + res.scenario.sim.dt) if res.t.size else 0.0})
    out.update(res.plant_figures or {})
    return out
