"""Replay a recording through the library's controller, open loop, and compare the commands.

``python -m dualarm_sim.replay BAG [--set controller.K_I=2.0 ...] [-o DIR]``

The controller of a recorded run answered, at every tick k it computed, the state of tick
k (``/joint_states``), the wrench row of tick k - ``sim.wrench_delay_steps``
(``/arm<i>/wrench``) and the reference at t_k (``/reference/trajectory``,
``/reference/internal_force``), and published its torques on ``/joint_commands`` (stamped
with the state's stamp). This module feeds the same inputs, tick by tick in the recorded
order, to the same controller object that :mod:`dualarm_sim.simulation.simulator` and the ROS
controller node call (:func:`dualarm_sim.control.controllers.make_controller`), and compares its
torques with the recorded ones: the difference per joint over time, the largest and when.
Open loop: the recorded states are the inputs whatever the replayed controller commands,
so a change (``--set``) shows what the controller would have commanded in the same
situation, not what the plant would then have done.

The parameters: the controller's declared values in the bag's ``/parameter_events`` if it
holds them (the node declares the whole scenario at start), else ``--scenario``; then the
live changes of ``/controller`` the bag holds, at the tick the recorder received them;
``--set`` overrides come last and win.

Which wrench row a tick used: on the sim clock the controller waits for the row the rule
names (:class:`dualarm_sim.simulation.inputs.InputBuffer`, exact). On the wall clock it must answer
on time and takes the newest complete row when that one is late; the recorded
``/controller/state`` shows which, as its measured internal-force error e_FI = F_I(F_e) -
F_Id (eq. 7) is a function of the row alone. ``--pairing recorded`` (the default) uses, for
every tick with a recorded state, the row whose e_FI matches; ``--pairing rule`` uses the
rule's row, so the difference it shows is what the late samples changed.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

from dualarm_sim import cli
from dualarm_sim.control.controllers import Measurement, controller_params, make_controller
from dualarm_sim.errors import DualarmError, ParameterError
from dualarm_sim.simulation.inputs import StreamedReference
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.names import joint_names
from dualarm_sim.params.scenario import check_overrides, parameter_names, parse_override
from dualarm_sim.recordings.cdr import stamp_ns
from dualarm_sim.recordings.errors import BagError
from dualarm_sim.recordings.reader import Recording, bag_topics, read_recording
from dualarm_sim.recordings.scenario import recorded_scenario
from dualarm_sim.recordings.streams import (COMMANDS, CONTROLLER_STATE, INTERNAL_FORCE, STATES, TRAJECTORY, Streams,
                                 arms_recorded, streams)
from dualarm_sim.model.sensing import object_state_from_joints
from dualarm_sim.ticks import step_ns, tick_after, tick_of
from dualarm_sim import json_text

CONTROLLER_NODE = "/controller"
#: How many rows before the rule's a late tick may have used (the node's buffer keeps 64).
ROW_SEARCH = 64
#: The topics the replay reads (and every ``/arm<i>/wrench``).
TOPICS = (STATES, COMMANDS, CONTROLLER_STATE, TRAJECTORY, INTERNAL_FORCE, "/parameter_events", "/clock")


# ------------------------------------------------------------------ the bag
def load(bag) -> Recording:
    """The controller's inputs, outputs and parameters in ``bag``, decoded."""
    topics = [t for t in bag_topics(bag)[0] if t in TOPICS or (t.startswith("/arm") and t.endswith("/wrench"))]
    rec = read_recording(bag, topics)
    missing = [t for t, have in ((STATES, rec.of(STATES)), (COMMANDS, rec.of(COMMANDS)),
                                 ("/arm<i>/wrench", arms_recorded(rec)), (TRAJECTORY, rec.of(TRAJECTORY)),
                                 (INTERNAL_FORCE, rec.of(INTERNAL_FORCE))) if not have]
    if missing:
        raise BagError(f"{rec.path}: no messages on {', '.join(missing)}: the replay needs the controller's "
                       "inputs and its /joint_commands")
    return rec


def scenario_for(rec: Recording, scenario: str, overrides: dict):
    """The scenario the replay runs (:mod:`dualarm_sim.recordings.scenario`, then ``--set``)
    and a sentence saying where its parameters come from."""
    rs = recorded_scenario(rec, CONTROLLER_NODE, scenario)
    return _overridden(rs.scenario, overrides), rs.source


def _overridden(sc, overrides: dict):
    sc, errors = check_overrides(sc, overrides)
    if errors:
        raise ParameterError("; ".join(errors))
    return sc


class RecordedReference:
    """The recorded reference windows, merged in their recorded order up to the tick asked
    for, into the node's :class:`StreamedReference` (which keeps 2 s behind)."""

    def __init__(self, rec: Recording, epoch_ns: int, dt_ns: int, dt: float):
        self.ref = StreamedReference(dt)
        self.epoch_ns, self.dt_ns = epoch_ns, dt_ns
        self.traj = [self._knots(m) for _l, _p, _s, m in rec.of(TRAJECTORY)]
        self.force = [self._points(m) for _l, _p, _s, m in rec.of(INTERNAL_FORCE)]
        self.i_traj = self.i_force = 0

    def _tick(self, m, p) -> int:
        return tick_of(stamp_ns(m["header"]["stamp"]) + stamp_ns(p["time_from_start"]), self.epoch_ns, self.dt_ns)

    def _knots(self, m):
        pts = m["points"]
        first = self._tick(m, pts[0]) if pts else None
        return first, [(tuple(p["positions"]), tuple(p["velocities"]), tuple(p["accelerations"])) for p in pts]

    def _points(self, m):
        pts = [(self._tick(m, p), tuple(p["effort"])) for p in m["points"]]
        return (pts[0][0] if pts else None), pts

    def sample(self, k: int):
        """The reference at tick k; LookupError if the recorded windows do not cover it.

        Merged: every window that starts at or before tick k, in the recorded order (the
        window a tick needs starts at or before it; those further ahead wait, as the node
        refuses windows too far ahead). A window the recorder lost leaves a gap only where
        no other window covers it.
        """
        t = k * self.ref.dt
        while self.i_traj < len(self.traj) and (self.traj[self.i_traj][0] is None or self.traj[self.i_traj][0] <= k):
            first, knots = self.traj[self.i_traj]
            if first is not None:
                self.ref.add_trajectory(first, knots)
            self.i_traj += 1
        while self.i_force < len(self.force) and (self.force[self.i_force][0] is None or self.force[self.i_force][0] <= k):
            self.ref.add_internal_force(self.force[self.i_force][1], k)
            self.i_force += 1
        return self.ref.sample(t)


# ------------------------------------------------------------ the replay
@dataclass
class Replayed:
    """What the replay computed, per tick it replayed, and what it could not replay."""

    ticks: list = field(default_factory=list)
    recorded: list = field(default_factory=list)   # torques flat, per tick
    replayed: list = field(default_factory=list)
    row_used: list = field(default_factory=list)   # the wrench row's tick
    late: int = 0            # ticks that used an older row than the rule's (recorded pairing)
    unmatched: int = 0       # ticks whose recorded e_FI matched no row held (the rule's used)
    checked: int = 0         # ticks with a recorded /controller/state to check the pairing on
    uncompared: int = 0      # ticks replayed whose recorded command the bag lacks
    missing: dict = field(default_factory=dict)    # reason -> ticks not replayed
    skipped: list = field(default_factory=list)    # the ticks not replayed
    changes: list = field(default_factory=list)    # (tick, names) live changes applied


def _matches(a, b) -> bool:
    return all(abs(x - y) <= 1e-12 * (1.0 + abs(y)) for x, y in zip(a, b))


def choose_row(rows: dict, e_rec, j_rule: int, F_Id, out: Replayed):
    """The wrench row a tick is replayed with: ``(row tick, row)`` or None. ``rows``: tick ->
    row (:meth:`~dualarm_sim.recordings.streams.Streams.rows`); ``e_rec``: the tick's recorded
    e_FI (None: take the rule's row, tick ``j_rule``)."""
    if e_rec is not None:
        out.checked += 1
        for j in range(j_rule, j_rule - ROW_SEARCH, -1):
            row = rows.get(j)
            if row is not None:
                F_I = MultiArmSystem.internal_force(row)
                if _matches([f - d for f, d in zip(F_I, F_Id)], e_rec):
                    out.late += j != j_rule
                    return j, row
        out.unmatched += 1
    row = rows.get(j_rule)
    return None if row is None else (j_rule, row)


def _live_changes(rec: Recording, sc, epoch_ns: int, dt_ns: int, overrides: dict) -> list:
    """``[(tick, scenario after the change, names)]``: each live set of the controller's gains
    from the tick after the recorder received it (the node applies a set at its next tick),
    with ``--set`` reapplied on top."""
    out = []
    known = set(parameter_names(len(sc.arms)))
    for log_ns, values in rec.changes(CONTROLLER_NODE):
        values = {n: v for n, v in values.items() if n in known and v is not None}
        if not values:
            continue
        sc, errors = check_overrides(sc, values)
        if errors:
            raise ParameterError("a live change in the bag: " + "; ".join(errors))
        out.append((tick_after(log_ns, epoch_ns, dt_ns), _overridden(sc, overrides), sorted(values)))
    return out


def replay(rec: Recording, sc, overrides: dict, pairing: str = "recorded") -> tuple[Replayed, str]:
    """Run ``sc``'s controller on the recorded inputs of every tick the recorded controller
    commanded, in order; returns what it computed and the clock the bag was recorded on."""
    epoch_ns, clock = rec.epoch_ns(), rec.clock()
    dt = sc.sim.dt
    dt_ns = step_ns(dt)
    st = streams(rec, len(sc.arms), dt, epoch_ns)
    rows = st.rows()
    ref = RecordedReference(rec, epoch_ns, dt_ns, dt)
    ctrl = make_controller(sc, compiled=sc.graph.compiled_kernels)
    changes = _live_changes(rec, sc, epoch_ns, dt_ns, overrides)
    d_F = sc.sim.wrench_delay_steps
    out = Replayed()
    for k in sorted(set(st.commands) | set(st.e_FI)):  # the ticks the recorded controller computed
        tau_rec = st.commands.get(k)
        while changes and changes[0][0] <= k:
            _, changed, names = changes.pop(0)
            ctrl.set_params(controller_params(changed))  # gains only, as the node: memory kept
            out.changes.append((k, names))
        state = _state(st, k)
        try:
            r = ref.sample(k)
        except LookupError:
            r = None
        e_rec = st.e_FI.get(k) if pairing == "recorded" else None
        chosen = None if r is None else choose_row(rows, e_rec, max(k - d_F, -1), r.F_Id, out)
        if state is None or chosen is None:
            why = ("its state" if state is None else "its reference" if r is None else "its wrench row")
            out.missing[why] = out.missing.get(why, 0) + 1
            out.skipped.append(k)
            continue
        (qs, qds), (j, row) = state, chosen
        t = k * dt
        x, xd = object_state_from_joints(ctrl.model, qs, qds)
        taus = ctrl.update(t, dt, Measurement(t, x, xd, qs, qds, row), r)
        if tau_rec is None:  # computed, but the recorder lost the command: nothing to compare
            out.uncompared += 1
            continue
        out.ticks.append(k)
        out.recorded.append(tau_rec)
        out.replayed.append([v for tau in taus for v in tau])
        out.row_used.append(j)
    return out, clock


def _state(st: Streams, k: int):
    """``(q, qd)`` of tick k, per arm, or None."""
    p, v = st.position.get(k), st.velocity.get(k)
    if p is None:
        return None
    return [(p[2 * i], p[2 * i + 1]) for i in range(st.k)], [(v[2 * i], v[2 * i + 1]) for i in range(st.k)]


# ------------------------------------------------------------ the comparison
def compare(res: Replayed, dt: float, k_arms: int) -> dict:
    """Per joint: the largest |replayed - recorded| (N*m), when, its RMS, the largest |tau|."""
    import numpy as np

    names = joint_names(k_arms)
    if not res.ticks:
        return {"joints": {}, "largest": None}
    t = np.asarray(res.ticks) * dt
    diff = np.asarray(res.replayed) - np.asarray(res.recorded)
    joints = {}
    for i, n in enumerate(names):
        a = np.abs(diff[:, i])
        j = int(np.argmax(a))
        joints[n] = {"max_abs_diff_Nm": float(a[j]), "at_t_s": float(t[j]) if a[j] > 0 else None,
                     "rms_diff_Nm": float(np.sqrt(np.mean(diff[:, i] ** 2))),
                     "max_abs_tau_recorded_Nm": float(np.max(np.abs(np.asarray(res.recorded)[:, i])))}
    worst = max(names, key=lambda n: joints[n]["max_abs_diff_Nm"])
    w = joints[worst]
    largest = {"joint": worst, "diff_Nm": w["max_abs_diff_Nm"], "t_s": w["at_t_s"],
               "tick": None if w["at_t_s"] is None else int(round(w["at_t_s"] / dt))}
    before = None
    if res.skipped:  # what the replay reproduces while it has fed every tick the controller computed
        first = min(res.skipped)
        a = np.abs(diff[np.asarray(res.ticks) < first])
        before = {"first_tick_not_replayed": first, "t_s": first * dt,
                  "max_abs_diff_Nm": float(a.max()) if a.size else None}
    return {"joints": joints, "largest": largest, "before_first_tick_not_replayed": before}


def table(cmp: dict) -> list[str]:
    """The comparison as printed lines."""
    lines = [f"  {'joint':<14}{'max |dtau|':>12}{'at t':>10}{'rms dtau':>12}{'max |tau|':>12}",
             f"  {'':<14}{'N*m':>12}{'s':>10}{'N*m':>12}{'N*m':>12}"]
    for n, j in cmp["joints"].items():
        at = "-" if j["at_t_s"] is None else f"{j['at_t_s']:.3f}"
        lines.append(f"  {n:<14}{j['max_abs_diff_Nm']:>12.3e}{at:>10}{j['rms_diff_Nm']:>12.3e}"
                     f"{j['max_abs_tau_recorded_Nm']:>12.3f}")
    return lines


# ------------------------------------------------------------ outputs
def write_outputs(out_dir: Path, res: Replayed, summary: dict, dt: float, k_arms: int) -> list[str]:
    """summary.json, replay.npz (the arrays) and, with matplotlib, replay.png; the names written."""
    import numpy as np

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json_text.dumps(summary, indent=2) + "\n")
    t = np.asarray(res.ticks, dtype=float) * dt
    np.savez_compressed(out_dir / "replay.npz", t=t, tick=np.asarray(res.ticks, dtype=np.int64),
                        tau_recorded=np.asarray(res.recorded), tau_replayed=np.asarray(res.replayed),
                        wrench_row_tick=np.asarray(res.row_used, dtype=np.int64), joint_names=np.asarray(joint_names(k_arms)))
    written = ["summary.json", "replay.npz"]
    try:
        from dualarm_sim.drawing.plotting import save
    except ImportError:
        return written
    save(replay_figure(t, res, summary["caption"], k_arms), out_dir / "replay.png")
    return written + ["replay.png"]


def replay_figure(t, res: Replayed, caption: str, k_arms: int):
    """replay.png: replayed minus recorded torque of each joint against plant time ``t`` (s),
    one legend and the ``caption`` under the plot (:mod:`dualarm_sim.drawing.plotting`)."""
    import numpy as np

    from dualarm_sim.drawing.plotting import figure, footer, styled

    @styled
    def draw():
        fig = figure((8.0, 4.5))
        ax = fig.add_subplot()
        if res.ticks:
            diff = np.asarray(res.replayed) - np.asarray(res.recorded)
            for i, n in enumerate(joint_names(k_arms)):
                ax.plot(t, diff[:, i], lw=0.8, label=n)
        ax.set_xlabel("plant time t (s)")
        ax.set_ylabel("replayed - recorded torque (N m)")
        fig.suptitle("replay: the controller's torque again, against the recorded one")
        footer(fig, *ax.get_legend_handles_labels(), caption)
        return fig
    return draw()


def describe(res: Replayed, clock: str, pairing: str) -> list[str]:
    """What the replay did, in lines: the pairing, the ticks it could not replay, live changes."""
    lines = []
    if pairing == "recorded":
        lines.append(f"pairing: the wrench row each tick used, as /controller/state shows: {res.checked} ticks checked, "
                     f"{res.late} used an older row than the rule (late samples)"
                     + (f", {res.unmatched} matched no row in the bag (replayed with the rule's)" if res.unmatched else ""))
    else:
        lines.append(f"pairing: the rule (tick k takes the wrench row of k - sim.wrench_delay_steps), "
                     f"as the sim clock does; on the {clock} clock late samples show as differences")
    if res.uncompared:
        lines.append(f"{res.uncompared} ticks replayed (a /controller/state shows them computed) without a recorded "
                     "command to compare with")
    if res.missing:
        lines.append("not replayed: " + ", ".join(f"{n} ticks missing {why} in the bag" for why, n in res.missing.items())
                     + " (the controller's memory then misses those updates)")
    for k, names in res.changes:
        lines.append(f"live change applied from tick {k}: {', '.join(names)}")
    return lines


def build_parser():
    ap = cli.parser(
        "dualarm-replay",
        "Replay a recording through the library's controller, open loop: feed it the recorded states, "
        "wrenches and references of every tick, and compare its torques with the recorded /joint_commands. "
        "Parameters: the controller's as the bag's /parameter_events hold them (else --scenario), then --set.",
        ["dualarm-replay out/bag",
         "dualarm-replay out/bag --set controller.K_I=2.0 -o out/replay_KI2",
         "dualarm-replay out/bag --pairing rule   # what late wrench samples changed"])
    ap.add_argument("bag", type=Path, help="a rosbag2 MCAP bag (directory or .mcap file) recorded with the controller running")
    cli.add_scenario(ap)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter for the replay, e.g. controller.K_I=2.0 (repeatable)")
    ap.add_argument("--pairing", choices=("recorded", "rule"), default="recorded",
                    help="wrench row per tick: the one the recorded controller used (/controller/state), "
                         "or the rule's (k - sim.wrench_delay_steps)")
    cli.add_output(ap, "replay")
    return ap


def run(args) -> dict:
    """Read, replay, compare, write; prints as it goes and returns the summary."""
    overrides = dict(parse_override(s) for s in args.set)
    rec = load(args.bag)
    sc, where = scenario_for(rec, args.scenario, overrides)
    res, clock = replay(rec, sc, overrides, args.pairing)
    k_arms, dt = len(sc.arms), sc.sim.dt
    cmp = compare(res, dt, k_arms)
    span = f"t = {res.ticks[0] * dt:.3f} .. {res.ticks[-1] * dt:.3f} s" if res.ticks else "none"
    sets = ", ".join(args.set) or "no --set"
    print(f"replay: bag {args.bag}, {clock} clock, {len(rec.of(COMMANDS))} recorded commands")
    print(f"parameters: {where}; {sets}")
    notes = describe(res, clock, args.pairing)
    for line in notes:
        print(line)
    print(f"replayed {len(res.ticks)} ticks ({span}); replayed minus recorded torque per joint:")
    for line in table(cmp):
        print(line)
    lg = cmp["largest"]
    if lg is not None:
        print(f"largest difference: {lg['diff_Nm']:.3e} N*m" + (f" on {lg['joint']} at t = {lg['t_s']:.3f} s (tick {lg['tick']})"
                                                               if lg["t_s"] is not None else " (the replay reproduces every command)"))
    b = cmp.get("before_first_tick_not_replayed")
    if b is not None and b["max_abs_diff_Nm"] is not None:
        print(f"before the first tick not replayed (t = {b['t_s']:.3f} s): largest difference {b['max_abs_diff_Nm']:.3e} N*m")
    summary = {"bag": str(Path(args.bag).resolve()), "clock": clock, "parameters": where, "overrides": overrides,
               "pairing": args.pairing, "notes": notes, "ticks_replayed": len(res.ticks),
               "ticks_not_replayed": res.missing, "pairing_checked": res.checked, "late_wrench_rows": res.late,
               "unmatched_rows": res.unmatched, "live_changes": [{"tick": k, "names": n} for k, n in res.changes],
               "comparison": cmp,
               "caption": f"replay of {Path(args.bag).name} ({clock} clock), {sets}, pairing {args.pairing}"}
    write_outputs(args.output, res, summary, dt, k_arms)
    return summary


@cli.command
def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    cli.output_dir(ap, args)
    try:
        run(args)
    except (DualarmError, OSError) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(cli.wrote("replay", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
