"""Offline analysis of one recording: the library's metrics, loop timing and message loss.

The one-bag library under ``python -m dualarm_ros.analyze`` (:mod:`dualarm_ros.analyze`, the
command) and :mod:`dualarm_ros.compare` (several runs side by side), both of which use it.

Decodes the bag without ROS (:mod:`dualarm_sim.recordings`: the definitions the bag stores)
and lays the streams out on the control ticks the way :func:`dualarm_sim.simulation.simulator.simulate`
does (:func:`dualarm_sim.recordings.streams.run_arrays`):

- ``x`` (object position) from ``/object/state``, ``x_d`` from the ``/reference/trajectory``
  knots, so ``e = x - x_d``;
- ``tau`` from ``/joint_commands`` (the command for the state of the same stamp);
- ``e_FI = F_I - F_Id``: F_I by eq. (7) (:meth:`MultiArmSystem.internal_force`) from the
  ``/arm<i>/wrench`` samples of each tick, F_Id from ``/reference/internal_force``.

The control period is the spacing of the ``/joint_states`` stamps (their median
difference), unless ``--dt`` gives it. Plant time 0 is the recording's epoch
(:meth:`~dualarm_sim.recordings.reader.Recording.epoch_ns`). Parameter changes
(``changed_parameters`` and ``deleted_parameters`` of ``/parameter_events``) are listed with
their times: plant time (the event's stamp minus the epoch) when the bag holds the
reference, else bag time (log time minus the bag's start).

The metrics are :func:`dualarm_sim.analysis.metrics.summarize` (MSE at the paper's instants,
settling, RMSE, internal-force error, chattering, effort), under the keys of the
reproduction's per-scenario summary. Loop timing uses the DDS times the recorder kept: the
controller period is the spacing of the commands' publish times, the state-to-command
latency the command's publish (or receive) time minus the publish time of the state with
the same stamp. Loss: per topic the DDS sequence gaps (single-publisher topics), the
ticks missing between the first and last stamp of the 1 kHz streams, and the recorder's
own counts (``custom_data``).

The command writes the summary (:func:`markdown`), the paper's figures and one CSV per topic
(:func:`write_csvs`).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from dualarm_sim.analysis.metrics import percentile, summarize_arrays
from dualarm_sim.recordings.cdr import stamp_ns
from dualarm_sim.recordings.metadata import RECORDER_STATS_KEY
from dualarm_sim.recordings.reader import Recording, parameter_value, read_recording
from dualarm_sim.recordings.streams import (COMMANDS, STATES, TRAJECTORY, arms_recorded, bag_period, run_arrays,
                                            streams)
from dualarm_sim.ticks import step_ns, tick_of

NS = 1_000_000_000
STAMPED_STREAMS = ("/joint_states", "/object/state", "/joint_commands", "/controller/state")


def _stamp(m) -> int:
    return stamp_ns(m["header"]["stamp"])


def _stats_ms(v_ns) -> dict:
    v = np.sort(np.asarray(v_ns, dtype=float)) / 1e6
    return {"n": int(v.size), "p50_ms": percentile(v, 0.5), "p99_ms": percentile(v, 0.99),
            "max_ms": float(v.max()) if v.size else float("nan"), "mean_ms": float(v.mean()) if v.size else float("nan")}


def loop_timing(rec: Recording, dt: float, epoch_ns: int = 0) -> dict:
    """Controller period and state-to-command latency from the recorded DDS times."""
    dt_ns = step_ns(dt)
    cmds = rec.of(COMMANDS)
    out = {}
    pub = np.array([p for _, p, _, _ in cmds], dtype=np.int64)
    if pub.size > 1:
        per = np.diff(pub)
        out["controller_period"] = _stats_ms(per)
        out["controller_period_error"] = _stats_ms(np.abs(per - dt_ns))
        span = (pub[-1] - pub[0]) / NS
        out["controller_rate_hz"] = float((pub.size - 1) / span) if span > 0 else float("nan")
    states = {}
    for _, p, _, m in rec.of(STATES):
        states.setdefault(tick_of(_stamp(m), epoch_ns, dt_ns), []).append(p)
    lat_pub, lat_recv = [], []
    for log, p, _, m in cmds:
        sp = states.get(tick_of(_stamp(m), epoch_ns, dt_ns))
        if not sp:
            continue
        before = [s for s in sp if s <= p]  # the (re-)offer of that state the controller answered
        s = max(before) if before else sp[0]
        lat_pub.append(p - s)
        lat_recv.append(log - s)
    out["state_to_command_latency"] = _stats_ms(lat_pub)
    # Log times are receive times on the wall clock, or sim time (use_sim_time): only the
    # former give a receive latency.
    if lat_recv and abs(float(np.median(lat_recv))) < 10 * NS:
        out["state_to_command_received_latency"] = _stats_ms(lat_recv)
    return out


def message_loss(rec: Recording, dt: float, epoch_ns: int = 0) -> dict:
    """Per topic: count, DDS sequence gaps (one publisher), missing ticks (stamped streams)."""
    dt_ns = step_ns(dt)
    topics = rec.metadata["topics_with_message_count"]
    pubs = {t["topic_metadata"]["name"]: len(t["topic_metadata"].get("offered_qos_profiles") or []) for t in topics}
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in topics}
    out = {}
    for topic, lst in sorted(rec.messages.items()):
        row = {"messages": len(lst), "metadata_count": counts.get(topic)}
        # ticks_without_message: lost messages on the plant's streams; ticks the controller
        # skipped (wall clock) on the command streams
        seqs = [s for _, _, s, _ in lst]
        if pubs.get(topic) == 1 and seqs and all(seqs):
            srt = sorted(seqs)
            row["first_seq"], row["last_seq"] = srt[0], srt[-1]
            row["seq_gaps"] = int(srt[-1] - srt[0] + 1 - len(set(srt)))
        if topic in STAMPED_STREAMS or (topic.startswith("/arm") and topic.endswith("/wrench")):
            ticks = sorted({tick_of(_stamp(m), epoch_ns, dt_ns) for _, _, _, m in lst})
            if ticks:
                row["first_tick"], row["last_tick"] = ticks[0], ticks[-1]
                row["ticks_without_message"] = int(ticks[-1] - ticks[0] + 1 - len(ticks))
        out[topic] = row
    return out


def parameter_changes(rec: Recording, epoch_ns: int | None, bag_start_ns: int) -> list[dict]:
    """Every parameter set or deleted during the recording, in time order.

    Each change: ``node``, ``name``, ``value`` (None when deleted), ``time_s`` and
    ``time_base`` -- ``"plant"`` (event stamp minus ``epoch_ns``) when the epoch is
    known, else ``"bag"`` (log time minus ``bag_start_ns``).  Declarations at start-up
    (``new_parameters``) are not changes and are left out.
    """
    out = []
    for log_ns, _pub, _seq, m in rec.of("/parameter_events"):
        if epoch_ns is not None:
            base, t = "plant", (stamp_ns(m["stamp"]) - epoch_ns) / NS
        else:
            base, t = "bag", (log_ns - bag_start_ns) / NS
        for p in m["changed_parameters"]:
            out.append({"time_s": t, "time_base": base, "node": m["node"], "name": p["name"],
                        "value": parameter_value(p["value"])})
        for p in m["deleted_parameters"]:
            out.append({"time_s": t, "time_base": base, "node": m["node"], "name": p["name"], "value": None})
    return sorted(out, key=lambda c: c["time_s"])


def format_change(c: dict) -> str:
    """One line of the report for a parameter change.

    >>> format_change({"time_s": 2.5, "time_base": "plant", "node": "/controller",
    ...                "name": "controller.K_I", "value": 0.6})
    't = 2.500 s (plant time): /controller controller.K_I = 0.6'
    """
    what = "deleted" if c["value"] is None else f"= {c['value']}"
    return f"t = {c['time_s']:.3f} s ({c['time_base']} time): {c['node']} {c['name']} {what}"


def _finite(v):
    if isinstance(v, list):
        return [_finite(x) for x in v]
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    return None if isinstance(v, float) and not math.isfinite(v) else v


def analyze(bag, dt: float | None = None):
    """(summary, :class:`~dualarm_sim.analysis.run_arrays.RunArrays`, :class:`~dualarm_sim.recordings.reader.Recording`)
    of the bag at ``bag`` (a directory or one ``.mcap``).

    ``dt`` (s) overrides the control period found in the bag
    (:func:`~dualarm_sim.recordings.streams.bag_period`); with neither, 1 ms.
    """
    rec = read_recording(bag)
    metadata = rec.metadata
    epoch_ns = rec.epoch_ns()
    found = bag_period(rec)
    dt_source = "--dt" if dt is not None else "/joint_states stamps" if found else "default (no /joint_states)"
    dt = dt if dt is not None else found if found else 0.001
    arr = run_arrays(streams(rec, arms_recorded(rec), dt, epoch_ns))
    summary = {"bag": str(rec.path), "dt_s": dt, "dt_source": dt_source, "epoch_ns": epoch_ns,
               "ticks": arr.size, "duration_s": float(arr.t[-1] + dt) if arr.size else 0.0}
    if arr.size:
        summary.update(summarize_arrays(arr))
    summary.update({"diverged": False, "diverged_at_s": None, "cause": None})
    summary["loop_timing"] = loop_timing(rec, dt, epoch_ns)
    summary["messages"] = message_loss(rec, dt, epoch_ns)
    custom = metadata.get("custom_data") or {}
    if RECORDER_STATS_KEY in custom:
        try:
            summary["recorder"] = json.loads(custom[RECORDER_STATS_KEY])
        except ValueError:
            summary["recorder"] = custom[RECORDER_STATS_KEY]
    summary["bag_message_count"] = metadata["message_count"]
    summary["bag_duration_s"] = metadata["duration"]["nanoseconds"] / NS
    summary["parameter_changes"] = parameter_changes(
        rec, epoch_ns if rec.of(TRAJECTORY) else None, metadata["starting_time"]["nanoseconds_since_epoch"])
    return _finite(summary), arr, rec


# ------------------------------------------------------------------------ exports
def _flatten(msg, prefix=""):
    """Scalar leaves of a decoded message in field order: name -> value (arrays as name.i)."""
    out = {}
    if isinstance(msg, dict):
        for f, v in msg.items():
            out.update(_flatten(v, f"{prefix}{f}."))
        return out
    if isinstance(msg, list):
        for i, v in enumerate(msg):
            out.update(_flatten(v, f"{prefix}{i}."))
        return out
    out[prefix[:-1]] = msg
    return out


def _rows(type_name: str, lst):
    for log, pub, seq, m in lst:
        base = {"log_time_ns": log, "publish_time_ns": pub, "sequence": seq}
        if type_name == "trajectory_msgs/msg/JointTrajectory":  # one row per knot
            for p in m["points"]:
                row = dict(base, stamp_ns=_stamp(m), time_from_start_ns=stamp_ns(p["time_from_start"]))
                for field in ("positions", "velocities", "accelerations", "effort"):
                    for j, v in zip(m["joint_names"], p[field]):
                        row[f"{field}.{j}"] = v
                yield row
        elif type_name == "diagnostic_msgs/msg/DiagnosticArray":  # one row per key
            for st in m["status"]:
                for kv in st["values"]:
                    yield dict(base, stamp_ns=_stamp(m), name=st["name"], level=int(st["level"]),
                               message=st["message"], key=kv["key"], value=kv["value"])
        elif type_name == "sensor_msgs/msg/JointState":  # columns named after the joints
            row = dict(base, stamp_ns=_stamp(m))
            for field in ("position", "velocity", "effort"):
                for j, v in zip(m["name"], m[field]):
                    row[f"{field}.{j}"] = v
            yield row
        else:
            yield dict(base, **_flatten(m))


def write_csvs(rec: Recording, out_dir: Path) -> list[Path]:
    """One CSV per topic of ``rec`` in ``out_dir``: a row per message (per knot of a trajectory,
    per key of a diagnostics array), a column per field."""
    out_dir.mkdir(parents=True, exist_ok=True)
    types = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in rec.metadata["topics_with_message_count"]}
    files = []
    for topic, lst in sorted(rec.messages.items()):
        rows = list(_rows(types.get(topic, ""), lst))
        if not rows:
            continue
        cols = list(dict.fromkeys(k for r in rows for k in r))
        path = out_dir / (topic.strip("/").replace("/", "_") + ".csv")
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)
        files.append(path)
    return files


def format_value(v) -> str:
    """A summary value as the report prints it: None as "-", floats to 3 digits, lists joined."""
    if v is None:
        return "-"
    if isinstance(v, list):
        return ", ".join(format_value(x) for x in v)
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def markdown(s: dict) -> str:
    lines = [f"# Analysis of `{s['bag']}`", "",
             f"{s['ticks']} control ticks ({s['duration_s']:g} s of plant time, dt {s['dt_s'] * 1e3:g} ms "
             f"from {s.get('dt_source', '--dt')}); "
             f"{s['bag_message_count']} messages over {s['bag_duration_s']:.3f} s of log time.", "",
             "## Metrics (dualarm_sim.analysis.metrics)", "", "| metric | value |", "|---|---|"]
    for key in ("mse", "settling_time_s", "rmse_m", "internal_force_error_rms_N", "internal_force_error_max_N",
                "chattering_Nm", "effort_rms_Nm"):
        if key in s:
            lines.append(f"| {key} | {format_value(s[key])} |")
    changes = s.get("parameter_changes") or []
    lines += ["", "## Parameter changes (/parameter_events)", ""]
    lines += [f"- {format_change(c)}" for c in changes] or ["None during the recording."]
    lt = s["loop_timing"]
    lines += ["", "## Loop timing (DDS publish/receive times)", "", "| quantity | n | p50 (ms) | p99 (ms) | max (ms) |",
              "|---|---|---|---|---|"]
    for key in ("controller_period", "controller_period_error", "state_to_command_latency",
                "state_to_command_received_latency"):
        if key in lt:
            v = lt[key]
            lines.append(f"| {key} | {v['n']} | {format_value(v['p50_ms'])} | {format_value(v['p99_ms'])} | {format_value(v['max_ms'])} |")
    if "controller_rate_hz" in lt:
        lines.append(f"\nController rate {format_value(lt['controller_rate_hz'])} Hz.")
    lines += ["", "## Messages and loss", "",
              "DDS sequence gaps are lost messages (single-publisher topics). Ticks without a message "
              "(between a stream's first and last stamp) are lost messages on the plant's streams, and "
              "ticks the controller skipped on the command streams.", "",
              "| topic | messages | in metadata | DDS seq first..last | seq gaps | ticks without a message |",
              "|---|---|---|---|---|---|"]
    for topic, r in s["messages"].items():
        seq = f"{r['first_seq']}..{r['last_seq']}" if "first_seq" in r else "-"
        lines.append(f"| `{topic}` | {r['messages']} | {r['metadata_count']} | {seq} | {format_value(r.get('seq_gaps'))} | "
                     f"{format_value(r.get('ticks_without_message'))} |")
    return "\n".join(lines) + "\n"
