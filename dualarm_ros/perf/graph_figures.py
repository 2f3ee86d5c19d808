"""What one run of the bench says: the graph's figures from its files, and the stalls the
witnesses saw.

:func:`graph_figures` reads a ``run_all --output --timing --record`` run's summary, the
plant's and the controller's timing files and the bag: ticks commanded, period error,
latency, ages, loss per topic, MSE, internal-force error, CPU (the figures
:mod:`.bench` describes). With ``--witness``, a plain loop per CPU
(:mod:`.loop_floor` ``--json``) runs beside the graph: :func:`witness_figures` gives the
machine's stalls inside the run, :func:`attribute_late_ticks` the plant's late ticks that
overlap one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dualarm_sim.analysis.metrics import distribution


def _bag_counts(bag: Path) -> dict:
    from dualarm_sim.recordings.reader import bag_metadata

    meta = bag_metadata(bag)
    return {t["topic_metadata"]["name"]: int(t["message_count"]) for t in meta["topics_with_message_count"]}


def graph_figures(work: Path, k: int, dt: float, duration: float) -> dict:
    """The bench figures of one run_all run whose --output, --timing and --record are in ``work``."""
    summary = json.loads((work / "out" / "summary.json").read_text())
    epoch_ns = int(summary["epoch_ns"])
    plant = dict(np.load(work / "timing" / "plant.npz"))
    ctrl = dict(np.load(work / "timing" / "controller.npz"))
    ticks = ctrl["tick_wall_ns"].astype(np.int64)
    if not ticks.size:  # the composed graph: the controller answers the plant's tick, in-process
        late = plant["tick_late_ns"].astype(np.int64)
        ticks = epoch_ns + np.arange(late.size, dtype=np.int64) * int(round(dt * 1e9)) + late
    period_err = np.abs(np.diff(ticks) - int(round(dt * 1e9))) / 1e6
    nominal = duration / dt
    sent_states = int(plant["sent"][0])
    sent = {"/joint_states": sent_states, "/object/state": sent_states,
            "/joint_commands": int(ctrl["commands_sent"][0]), "/controller/state": int(ctrl["states_sent"][0])}
    for i in range(k):
        sent[f"/arm{i + 1}/wrench"] = sent_states
    recorded = _bag_counts(work / "bag")
    per_topic = {t: {"sent": n, "recorded": recorded.get(t, 0), "lost": max(0, n - recorded.get(t, 0))}
                 for t, n in sent.items()}
    # Ticks achieved: distinct plant ticks in [0, duration) that got a command, as recorded.
    from dualarm_sim.names import joint_names
    from dualarm_sim.recordings.reader import raw_messages
    from dualarm_sim.ticks import step_ns, tick_of

    from ..runtime.cdr import joint_state_template

    tpl = joint_state_template(joint_names(k), ("effort",))
    answered = set()
    stamped = []
    for _topic, _ty, _log, _pub, _seq, data in raw_messages(work / "bag", topics=["/joint_commands"]):
        if tpl.matches(data):
            kk = tick_of(tpl.unpack(data)["stamp"], epoch_ns, step_ns(dt))
            answered.add(kk)
            stamped.append(kk)
    # Commands the plant should have received: those recorded up to the newest tick it
    # accepted one for. An answer to its last state can arrive after it stopped at the end
    # of the run; that is not a loss.
    last = int(plant["last_command_tick"][0]) if "last_command_tick" in plant else max(stamped, default=-1)
    due = sum(1 for kk in stamped if kk <= last)
    received_by_plant = int(plant["commands_accepted"][0]) + int(plant["commands_rejected"][0])
    per_topic["/joint_commands (plant)"] = {"sent": due, "recorded": received_by_plant,
                                            "lost": max(0, due - received_by_plant),
                                            "after_the_plant_stopped": len(stamped) - due}
    n = int(round(nominal))
    achieved = len([kk for kk in answered if 0 <= kk < n])
    return {
        "_epoch_ns": epoch_ns,
        "tick_ratio": achieved / nominal,
        "ticks_opened_ratio": int(ctrl["ticks"][0]) / nominal,
        "period_error_ms": distribution(period_err),
        "latency_ms": {k_: v for k_, v in distribution(plant["latency_ns"] / 1e6).items() if k_ != "p999"},
        "state_age_ms": distribution(ctrl["state_age_ns"] / 1e6),
        "reference_age_ms": distribution(ctrl["ref_age_ns"] / 1e6),
        "reference_lead_ms_min": float(np.min(ctrl["ref_lead_ns"]) / 1e6) if ctrl["ref_lead_ns"].size else math.nan,
        "plant_tick_late_ms": distribution(plant["tick_late_ns"] / 1e6),
        "lost_messages": int(sum(v["lost"] for v in per_topic.values())),
        "per_topic": per_topic,
        "mse": summary.get("mse", [math.nan, math.nan]),
        "internal_force_error_rms_N": summary.get("internal_force_error_rms_N", math.nan),
        "internal_force_error_in_time_rms_N": summary.get("internal_force_error_in_time_rms_N", math.nan),
        "internal_force_error_late_rms_N": summary.get("internal_force_error_late_rms_N", math.nan),
        "late_command_ticks": int(np.asarray(plant.get("late_command_ticks", [])).size),
        "hold_ticks": int(np.asarray(plant.get("hold_ticks", [])).size),
        "watchdog_engagements": int(plant["watchdog_engagements"][0]),
        "commands_late": int(plant["commands_late"][0]),
        "state_late": int(ctrl["state_late"][0]),
        "cpu_percent": summary.get("cpu_percent", {}),
    }


#: The witness outlives run_all's start-up (discovery, graph.start_delay) and the run.
WITNESS_EXTRA_S = 30.0


def witness_stalls(stdouts) -> list | None:
    """The union of the witnesses' stalls, (wall_ns, late_ns); None if none reported."""
    from .loop_floor import merge_stalls

    lists = []
    for out in stdouts:
        lines = [ln for ln in (out or "").splitlines() if ln.startswith("{")]
        if lines:
            lists.append(json.loads(lines[-1])["stall_list"])
    return merge_stalls(*lists) if lists else None


def witness_figures(stdouts, epoch_ns: int, dt: float, duration: float) -> dict:
    """The witnesses' stalls inside the run's window [epoch, epoch + duration)."""
    from .loop_floor import stall_figures

    stalls = witness_stalls(stdouts)
    if stalls is None:
        return {"stalls": None}
    end = epoch_ns + int(duration * 1e9)
    inside = [(t, late) for t, late in stalls if epoch_ns <= t < end]
    return stall_figures(inside, int(round(dt * 1e9)), int(round(duration / dt)))


def attribute_late_ticks(tick_late_ns, witness_stdouts, epoch_ns: int, dt: float,
                         threshold_ns: int = 1_000_000, slack_ns: int = 500_000) -> dict:
    """Plant ticks that started more than ``threshold_ns`` late (tick k is due at epoch + k dt;
    it catches up, so index = k), and how many of them overlap a stall a witness saw on
    any CPU (within ``slack_ns``): the plant's own lateness is what remains."""
    seen = witness_stalls(witness_stdouts)
    stalls = [(t - late - slack_ns, t + slack_ns) for t, late in (seen or [])]
    late = np.asarray(tick_late_ns, dtype=np.int64)
    period = int(round(dt * 1e9))
    idx = np.nonzero(late > threshold_ns)[0]
    during = 0
    own = []
    for k in idx:
        a = epoch_ns + int(k) * period
        b = a + int(late[k])
        if any(s0 < b and a < s1 for s0, s1 in stalls):
            during += 1
        else:
            own.append(int(late[k]))
    return {"late_over_1ms": int(idx.size), "during_machine_stalls": during,
            "max_ms": float(late.max() / 1e6) if late.size else float("nan"),
            "max_outside_stalls_ms": float(max(own) / 1e6) if own else 0.0,
            "witness": seen is not None}
