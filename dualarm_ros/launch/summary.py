"""What ``run_all`` says about a run: the progress line while it runs, the summary at its end.

The summary (printed, and ``summary.json`` with ``--output``) says what each figure is:
its units and the part of the run it covers (the tracking and internal-force errors from
t = 1 s on, :data:`METRIC_T0_S`, as :func:`dualarm_sim.analysis.metrics.summarize`), the scenario
and every override, each live parameter change and each WARN or ERROR the nodes reported
on ``/diagnostics``, with its plant time, and only the figures that mean something on the
clock used: no loop timing on the sim clock, where the plant waits for every command.
``summary.json`` also has what it takes to run the same thing again (``command``,
``scenario``, ``overrides``, ``clock``, ``duration_s``, ``version``: :mod:`.run_context`).

The last line printed says where the outputs are and the verdict: ``OK``, ``WARN``
(warnings, listed above), ``ERROR`` (an error during the run, or a child that died) or
``INCOMPLETE`` (the plant did not reach the duration).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from dualarm_sim.analysis.metrics import (PAPER_AMPLITUDE, PAPER_INSTANTS, SHORT_RUN_FIGURES, summarize_arrays,
                                 tracking_lost, why_absent)

from .monitor import collect, command_timing
from .run_context import run_context

#: The errors are summarised from this plant time on (s): the first second is the
#: transient from the initial state (dualarm_sim.analysis.metrics' ``t0``).
METRIC_T0_S = 1.0

#: Units of the summary's figures.
UNITS = {
    "ticks": "plant periods", "mse": "m^2 (x, y)", "rmse_m": "m (x, y)", "settling_time_s": "s (x, y)",
    "internal_force_error_rms_N": "N", "internal_force_error_max_N": "N", "chattering_Nm": "N*m",
    "effort_rms_Nm": "N*m", "safe_holds": "holds", "late_command_ticks": "plant periods",
    "hold_ticks": "plant periods", "in_time_ticks": "plant periods",
    "internal_force_error_in_time_rms_N": "N", "internal_force_error_in_time_max_N": "N",
    "late_affected_ticks": "plant periods", "internal_force_error_late_rms_N": "N",
    "internal_force_error_late_max_N": "N", "mse_in_time": "m^2 (x, y)", "mse_instants_in_time": "instants",
    "mse_instants_after_hold": "s", "tracking_lost_at_s": "s", "wall_time_s": "s", "wall_s_per_sim_s": "wall s per plant s",
}

#: The order the figures are printed in.
FIGURES = ("ticks", "mse", "rmse_m", "settling_time_s", "internal_force_error_rms_N", "internal_force_error_max_N",
           "chattering_Nm", "effort_rms_Nm", "safe_holds", "late_command_ticks", "hold_ticks", "in_time_ticks",
           "internal_force_error_in_time_rms_N", "internal_force_error_in_time_max_N", "late_affected_ticks",
           "internal_force_error_late_rms_N", "internal_force_error_late_max_N", "mse_in_time",
           "mse_instants_in_time", "mse_instants_after_hold")

#: The nodes' figures that describe real-time loop timing: reported on the wall clock
#: only (on the sim clock the plant waits for each command, so they measure nothing).
CONTROLLER_WALL = ("rate_hz", "period_error_ms_p50", "period_error_ms_p99", "period_error_ms_max", "overruns",
                   "missed_ticks", "state_age_ms_p50", "state_age_ms_max", "state_arrival_ms_p50",
                   "state_arrival_ms_p99", "state_late", "late_states_answered")
PLANT_WALL = ("latency_ms_p50", "latency_ms_p99", "latency_ms_max", "commands_late", "tick_late_ms_p50",
              "tick_late_ms_p99", "tick_late_ms_max", "published_ms_p50", "published_ms_p99",
              "wall_minus_plant_time_ms")

#: Printed from the nodes' last reports, per clock.
CONTROLLER_SHOWN = {"wall": ("rate_hz", "period_error_ms_p50", "period_error_ms_p99", "period_error_ms_max",
                             "compute_ms_p99", "overruns", "missed_ticks", "state_arrival_ms_p50",
                             "state_arrival_ms_p99", "input_rejected"),
                    "sim": ("compute_ms_p99", "input_rejected")}
PLANT_SHOWN = {"wall": ("latency_ms_p50", "latency_ms_p99", "latency_ms_max", "watchdog_engagements",
                        "commands_rejected", "commands_late", "tick_late_ms_p99", "tick_late_ms_max",
                        "published_ms_p50", "published_ms_p99", "step_cost_ms_p99", "engine",
                        "constraint_violation_max_m"),
               "sim": ("steps", "watchdog_engagements", "commands_rejected", "engine", "constraint_violation_max_m")}


# ------------------------------------------------------------------ progress line
def state_figures(names, values) -> tuple[float, float]:
    """|e| (m) and max |e_FI| (N) of one /controller/state, each taken by its name.

    >>> state_figures(["e_x", "e_y", "e_FI_arm1_fx", "tau_arm1_joint1"], [3e-3, 4e-3, -0.2, 15.0])
    (0.005, 0.2)
    """
    got = dict(zip(names, values))
    e = math.hypot(got.get("e_x", math.nan), got.get("e_y", math.nan))
    efi = max((abs(v) for n, v in got.items() if n.startswith("e_FI_")), default=math.nan)
    return e, efi


def progress_line(mon, t_plant: float, wall: float) -> str:
    """The line run_all prints about once a second: plant time, the newest tracking and
    internal-force errors, the controller's rate and the plant's status; before the first
    figures arrive, what it waits for."""
    ctrl = mon.diag.get("dualarm/controller")
    plant = mon.diag.get("dualarm/plant")
    st = mon.latest("state") if getattr(mon, "collecting", True) else None
    if st is not None:
        e, efi = state_figures(st.name, st.position)
    elif ctrl is not None and "tracking_error_m" in ctrl[2]:
        # The composed graph collects the states itself: the controller's 1 Hz figures.
        e = float(ctrl[2]["tracking_error_m"])
        efi = float(ctrl[2].get("internal_force_error_max_N", "nan"))
    else:
        e = efi = None
    if e is None:
        what = ("the first /controller/state" if getattr(mon, "collecting", True)
                else "the controller's first figures on /diagnostics")
        figures = f"waiting for {what}"
    else:
        figures = f"|e| = {e:9.3e} m  max|e_FI| = {efi:8.3e} N"
    if ctrl is None:
        rate = "controller: not heard yet"
    elif getattr(mon, "lockstep", False):
        rate = f"controller {ctrl[1] or '-'}"
    elif math.isfinite(rate_hz := float(ctrl[2].get("rate_hz", "nan"))):
        rate = f"controller {rate_hz:7.1f} Hz"
    else:
        rate = f"controller {ctrl[1] or 'starting'}"
    level = plant[1] if plant is not None else "not heard yet"
    holds = int(plant[2].get("watchdog_engagements", 0) or 0) if plant is not None else 0
    if holds:  # the plant's cumulative count: a hold is shown by the next line, however brief
        level = f"{level or '-'}; {holds} safe hold{'s' if holds != 1 else ''} so far"
    log = getattr(mon, "log", None)
    n = len(log.parameter_changes) if log is not None else 0
    changed = f"  {n} live parameter change{'s' if n != 1 else ''}" if n else ""
    return f"t = {t_plant:7.3f} s  {figures}  {rate}  plant: {level or '-'}{changed}  (wall {wall:6.1f} s)"


# ------------------------------------------------------------------ what happened
def timeline(log, epoch_ns: int) -> dict:
    """The monitor's events and parameter changes, in plant time (``t_s``; negative: before
    the plant's time 0, during start-up)."""
    def t(ns):
        return round((ns - epoch_ns) / 1e9, 6)

    events = []
    for ev in log.events:
        e = {"t_s": t(ev["stamp_ns"]), "level": ev["level"], "source": ev["source"], "message": ev["message"]}
        if "count" in ev:
            e["count"] = ev["count"]
        if "last_message" in ev:
            e["last_message"] = ev["last_message"]
        if "until_ns" in ev:
            e["until_s"] = t(ev["until_ns"])
        events.append(e)
    changes = [{"t_s": t(c["stamp_ns"]), "node": c["node"], "name": c["name"], "value": c["value"]}
               for c in log.parameter_changes]
    return {"events": events, "events_dropped": log.dropped, "parameter_changes": changes}


def for_clock(values: dict, clock: str, wall_only) -> dict:
    """A node's last report without the loop-timing figures on the sim clock."""
    return dict(values) if clock == "wall" else {k: v for k, v in values.items() if k not in wall_only}


def windows(t: np.ndarray) -> dict:
    """The part of the run each figure covers (``t``: plant time of the summarised ticks, s)."""
    instants = [w for w in PAPER_INSTANTS if t.size and w <= t[-1] + 1e-9]
    after = f"t >= {METRIC_T0_S:g} s" + (f" (to {t[-1]:.3f} s, the last tick summarised)" if t.size else "")
    band = f"{0.02 * PAPER_AMPLITUDE * 1e3:g} mm"
    return {"mse": "|e|^2 per axis at t = " + (", ".join(f"{w:g}" for w in instants) or "none") + " s (the "
                   "paper's instants 1, 4, ..., 28 s within the run)",
            "rmse_m": after, "settling_time_s": f"whole run: the last time |e| per axis exceeds {band}",
            "internal_force_error_rms_N": after + ", every arm and component",
            "internal_force_error_max_N": after + ", every arm and component",
            "internal_force_error_in_time_rms_N": after + ", ticks commanded in time (the plant's timing file)",
            "internal_force_error_in_time_max_N": after + ", ticks commanded in time (the plant's timing file)",
            "internal_force_error_late_rms_N": after + ", late or held ticks and the one after each",
            "internal_force_error_late_max_N": after + ", late or held ticks and the one after each",
            "in_time_ticks": after, "late_affected_ticks": after,
            "mse_in_time": "the paper's instants within the run that no safe hold came shortly before",
            "mse_instants_in_time": "the paper's instants within the run that no safe hold came shortly before",
            "mse_instants_after_hold": "the paper's instants a safe hold came shortly before",
            "late_command_ticks": "whole run (the plant's timing file)",
            "hold_ticks": "whole run (the plant's timing file)",
            "safe_holds": "whole run (ticks 0 to duration/dt - 1; a hold after the end is the teardown's)",
            "chattering_Nm": "whole run: mean |tau(k) - tau(k-1)| per period and joint",
            "effort_rms_Nm": "whole run: RMS joint torque",
            "ticks": "whole run: plant periods the monitor saw a controller state for",
            "controller_diagnostics": "the controller's last report: rates and percentiles over its last "
                                      "1000 ticks, counts over the whole run",
            "plant_diagnostics": "the plant's last report: percentiles over its last 1000 steps, counts over "
                                 "the whole run",
            "wall_time_s": "launcher start to end, including start-up and teardown"}


def ticks_of_the_run(arrays, duration: float, dt: float):
    """The rows of ``arrays`` of plant ticks 0 to duration / dt - 1, as an offline run of
    ``duration`` s has them: on the wall clock the plant ticks on until run_all stops it, and
    a figure of a 1 ms run must not come from the second of teardown after it."""
    from dataclasses import fields, replace

    keep = arrays.ticks < int(round(duration / dt))
    if keep.all():
        return arrays
    return replace(arrays, **{f.name: getattr(arrays, f.name)[keep] for f in fields(arrays)
                              if getattr(arrays, f.name) is not None})


def timing_of_the_run(plant_timing: dict | None, duration: float, dt: float) -> dict | None:
    """The plant's timing file with its late and held ticks cut to ticks 0 to duration / dt - 1,
    as :func:`ticks_of_the_run`: on the wall clock the plant ticks on until run_all stops it,
    and the controller, stopped with it, may stop answering first (a safe hold after the
    run's end is its teardown, not the run's).

    >>> cut = timing_of_the_run({"late_command_ticks": [5, 999, 1000], "hold_ticks": [998, 999, 1003, 1004],
    ...                          "sent": [7]}, 1.0, 1e-3)
    >>> cut["late_command_ticks"].tolist(), cut["hold_ticks"].tolist(), cut["sent"]
    ([5, 999], [998, 999], [7])
    """
    if plant_timing is None:
        return None
    end = int(round(duration / dt))
    out = dict(plant_timing)
    for key in ("late_command_ticks", "hold_ticks"):
        ticks = np.asarray(plant_timing.get(key, []), dtype=np.int64)
        out[key] = ticks[ticks < end]
    return out


def summarize_run(mon, sc, epoch_ns: int, args, wall: float, plant_timing: dict | None = None) -> dict:
    """The run's summary; with the plant's timing file (:func:`load_plant_timing`), also the
    internal-force error over ticks commanded in time and the late ones apart
    (:func:`command_timing`)."""
    arrays, objects = collect(mon, epoch_ns, sc.sim.dt, sc.k)
    arrays = ticks_of_the_run(arrays, args.duration, sc.sim.dt)
    plant_timing = timing_of_the_run(plant_timing, args.duration, sc.sim.dt)
    out = {"clock": args.clock, "duration_s": args.duration, "epoch_ns": epoch_ns, "ticks": arrays.size}
    ctx = run_context(args, sc)
    out.update({k: ctx[k] for k in ("scenario", "overrides", "version", "command", "outputs")})
    if arrays.size:
        out.update(summarize_arrays(arrays, t0=METRIC_T0_S))
        out["tracking_lost_at_s"] = tracking_lost(arrays.t, arrays.e)
        if plant_timing is not None:
            out.update(command_timing(arrays, plant_timing, sc.sim.dt, t0=METRIC_T0_S))
    ctrl = mon.diag.get("dualarm/controller")
    plant = mon.diag.get("dualarm/plant")
    out["controller_diagnostics"] = for_clock(ctrl[2], args.clock, CONTROLLER_WALL) if ctrl else {}
    out["plant_diagnostics"] = for_clock(plant[2], args.clock, PLANT_WALL) if plant else {}
    if "safe_holds" not in out and plant:
        # No timing file: the plant's last 1 s report (it misses a hold in the last second).
        out["safe_holds"] = int(plant[2].get("watchdog_engagements", 0))
    last_state = arrays.t[-1] + sc.sim.dt if arrays.size else 0.0  # rows end a tick before the last state
    plant_t = float(plant[2].get("sim_time_s", 0.0)) if plant else 0.0
    out["plant_time_reached_s"] = round(max(last_state, plant_t), 6)
    out["wall_time_s"] = wall
    out["wall_time_includes_startup"] = True
    if args.clock == "sim":  # on the wall clock it is 1 plus start-up: no figure
        out["wall_s_per_sim_s"] = wall / max(args.duration, 1e-9)
    out.update(timeline(mon.log, epoch_ns))
    out["metric_window_s"] = [METRIC_T0_S, float(arrays.t[-1]) if arrays.size else None]
    out["units"] = {k: v for k, v in UNITS.items() if k in out}
    out["windows"] = {k: v for k, v in windows(arrays.t).items() if k in out}
    out["scenario_values"] = _scenario_values(sc)
    out["_arrays"] = (arrays, objects)  # for run_all: run.npz (taken out of the summary before it is written)
    return out


#: A safe hold is put down to a controller or reference that died (or was restarted) when it
#: began within this window around the moment run_all saw the death (s of plant time): the
#: plant holds 10 ms after the last command, run_all notices up to a few hundred ms later,
#: and a restarted controller takes a second or more to command again.
CAUSE_BEFORE_S, CAUSE_AFTER_S = 2.0, 5.0


def explain_holds(s: dict) -> None:
    """Name the cause of each safe hold (``safe_hold_events``) from the child events; a hold
    no event explains is ``unexplained_safe_holds`` and makes the run an ERROR (:func:`verdict`).

    >>> s = {"safe_hold_starts_s": [3.01, 9.5], "child_events": [{"child": "controller", "died_at_s": 3.2,
    ...      "exit_code": -9, "action": "restarted"}]}
    >>> explain_holds(s); s["unexplained_safe_holds"], s["safe_hold_events"][0]["cause"]
    (1, "child 'controller' exited with code -9 at t = 3.200 s (restarted)")
    """
    events = []
    for t in s.get("safe_hold_starts_s", []):
        cause = None
        for c in s.get("child_events", []):
            died = c.get("died_at_s")
            if c.get("child") in ("controller", "reference", "graph", "plant") and died is not None \
                    and died - CAUSE_BEFORE_S <= t <= died + CAUSE_AFTER_S:
                cause = (f"child '{c['child']}' exited with code {c.get('exit_code')} at t = {died:.3f} s "
                         f"({c.get('action')})")
                break
        events.append({"t_s": t, "cause": cause})
    s["safe_hold_events"] = events
    s["unexplained_safe_holds"] = sum(e["cause"] is None for e in events)


def _scenario_values(sc) -> dict:
    from dualarm_sim.params.scenario import scenario_to_dict

    return scenario_to_dict(sc)


# ------------------------------------------------------------------ printing
def verdict(s: dict) -> tuple[str, str]:
    """``(level, last line)`` of a summary: ERROR, INCOMPLETE, WARN or OK.

    The line is :func:`dualarm_sim.cli.wrote`'s ("run_all: outputs in DIR", what every
    command ends with) followed by the verdict, so the last line says both. Errors are the
    nodes' ERROR reports and children that died (``child_events``, added by run_all); a
    restarted child is a warning.
    """
    from dualarm_sim.cli import wrote

    events, child = s.get("events", []), s.get("child_events", [])
    errors = [e for e in events if e["level"] == "ERROR"] + [c for c in child if c.get("action") != "restarted"]
    # A WARN before plant time 0 is start-up (a node waiting for the others), one from the end
    # of the run on is its teardown (the controller stopped before the plant): listed, not counted.
    reached, duration = s.get("plant_time_reached_s", 0.0), s.get("duration_s", 0.0)
    warns = [e for e in events if e["level"] != "ERROR" and 0.0 <= e["t_s"] < duration]
    warns += [c for c in child if c.get("action") == "restarted"]
    where = s.get("outputs", {}).get("dir")
    head = wrote("run_all", where) if where else "run_all: no outputs written (--output DIR keeps them)"
    n_w = f"{len(warns)} warning{'s' if len(warns) != 1 else ''}"
    unexplained = s.get("unexplained_safe_holds", 0)
    if unexplained:  # from the plant's whole-run counts: a hold nothing we know of caused
        first = next(e["t_s"] for e in s.get("safe_hold_events", []) if e["cause"] is None)
        errors = errors + [{"t_s": first, "source": "dualarm/plant",
                            "message": f"{unexplained} safe hold{'s' if unexplained != 1 else ''} with no known "
                                       "cause (the controller's commands stopped coming in time)"}]
    if s.get("tracking_lost_at_s") is not None:
        errors = errors + [{"t_s": s["tracking_lost_at_s"], "source": "tracking",
                            "message": "the tracking error left the settling band after it had settled"}]
    if errors:
        first = min(errors, key=lambda e: e.get("t_s", float("inf")))
        what = (f"t = {first['t_s']:.3f} s {first['source']}: {first['message']}" if "t_s" in first
                else f"child '{first['child']}' exited with code {first['exit_code']} ({first.get('action')})")
        level, body = "ERROR", (f"{len(errors)} error{'s' if len(errors) != 1 else ''} during the run "
                                f"(first: {what}), {n_w}, listed above")
    elif reached + 1e-6 < duration - 0.01:
        level, body = "INCOMPLETE", f"the plant reached t = {reached:.3f} s of {duration:g} s, {n_w}"
    elif warns:
        level, body = "WARN", f"{duration:g} s on the {s.get('clock')} clock with {n_w}, listed above"
    else:
        level, body = "OK", f"{duration:g} s on the {s.get('clock')} clock, no warnings or errors during the run"
    return level, f"{head}; {level}: {body}"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def summary_lines(s: dict) -> list[str]:
    """The printed summary, line by line; the last is the :func:`verdict`."""
    sc, ov = s.get("scenario", {}), s.get("overrides", {})
    lines = [f"run_all summary: scenario {sc.get('name')} ({sc.get('file') or 'file not found'}), clock "
             f"{s['clock']}, {s['duration_s']:g} s of plant time, dualarm {s.get('version')}"]
    sets = ov.get("set") or []
    lines.append(f"  overrides: {' '.join('--set ' + x for x in sets) or 'no --set'}; params file: "
                 f"{ov.get('params_file') or 'none'}")
    changes = s.get("parameter_changes", [])
    lines.append("  live parameter changes: " + ("none" if not changes else f"{len(changes)}"))
    lines += [f"    t = {c['t_s']:8.3f} s  {c['node']}  {c['name']} = {_fmt(c['value'])}" for c in changes]
    w = s.get("windows", {})
    lines.append(f"  figures (errors over t >= {s.get('metric_window_s', [METRIC_T0_S])[0]:g} s unless said):")
    for key in FIGURES:
        if key in s and not _absent(s[key]):
            lines.append(f"    {key:36s} {_fmt(s[key]):30s} {UNITS.get(key, ''):14s} {w.get(key, '')}")
        elif key in s and key in SHORT_RUN_FIGURES:  # a figure a short run cannot have: why
            lines.append(f"    {key:36s} {why_absent(key, s['duration_s'])}")
    clock = s["clock"] if s["clock"] in CONTROLLER_SHOWN else "wall"
    for node, shown in (("controller", CONTROLLER_SHOWN[clock]), ("plant", PLANT_SHOWN[clock])):
        d = s.get(f"{node}_diagnostics") or {}
        gone = [k for k in shown if k in d and str(d[k]).strip().lower() == "nan"]  # no sample in its window
        got = [f"{k} {d[k]}" for k in shown if k in d and k not in gone]
        if gone:
            got.append(f"absent: {', '.join(gone)} (no sample in the window of its last report)")
        if got:
            lines.append(f"  {node} (its last report): " + ", ".join(got))
    lines.append(_wall_line(s))
    lines += _event_lines(s)
    lines.append(verdict(s)[1])
    return lines


def _absent(v) -> bool:
    """A figure the run cannot have (NaN: no late tick to split off, no instant in a short
    run; ``null`` once read back from summary.json): left out of the printed summary, kept
    in summary.json."""
    vals = v if isinstance(v, (list, tuple)) else [v]
    return bool(vals) and any(x is None or (isinstance(x, float) and math.isnan(x)) for x in vals)


def _wall_line(s: dict) -> str:
    text = f"  wall time {s.get('wall_time_s', float('nan')):.1f} s, including start-up and teardown"
    if "wall_s_per_sim_s" in s:
        text += f" ({s['wall_s_per_sim_s']:.2f} wall s per plant s)"
    return text


def _event_lines(s: dict) -> list[str]:
    events = s.get("events", [])
    child = s.get("child_events", [])
    n = len(events) + len(child) + len(s.get("safe_hold_events", [])) + (s.get("tracking_lost_at_s") is not None)
    if not n:
        return ["  warnings and errors: none"]
    lines = [f"  warnings and errors ({n}; t: plant time of the nodes' 1 Hz report that "
             "first had it, t < 0: during start-up, t >= the duration: teardown):"]
    timed = []
    for e in events:
        until = (f" (until t = {e['until_s']:.3f} s)" if "until_s" in e
                 else "" if "count" in e else " (still at the end)")
        last = f"; last: {e['last_message']}" if "last_message" in e else ""
        timed.append((e["t_s"], f"{e['level']:5s} {e['source']}: {e['message']}{last}{until}"))
    for c in child:
        level = "WARN" if c.get("action") == "restarted" else "ERROR"
        timed.append((c.get("died_at_s", 0.0), f"{level:5s} child '{c['child']}' exited with code {c['exit_code']}: "
                                               f"{c.get('action')}"))
    for h in s.get("safe_hold_events", []):
        timed.append((h["t_s"], "ERROR dualarm/plant: safe hold, no known cause" if h["cause"] is None
                      else f"WARN  dualarm/plant: safe hold, caused by {h['cause']}"))
    if s.get("tracking_lost_at_s") is not None:
        timed.append((s["tracking_lost_at_s"], "ERROR tracking: |e| left the settling band after it had settled"))
    lines += [f"    t = {t:8.3f} s  {text}" for t, text in sorted(timed, key=lambda x: x[0])]
    if s.get("events_dropped"):
        lines.append(f"    ... and {s['events_dropped']} more, not kept")
    return lines


def print_summary(s: dict, last_line: bool = True) -> None:
    """Print :func:`summary_lines`, the verdict last unless ``last_line`` is False (the caller
    prints ``s["verdict_line"]`` itself, after writing the outputs); the verdict also goes
    into the summary (``verdict``, ``verdict_line``)."""
    s["verdict"], s["verdict_line"] = verdict(s)
    lines = summary_lines(s)
    for line in lines if last_line else lines[:-1]:
        print(line)
    sys.stdout.flush()
