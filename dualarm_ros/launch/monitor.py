"""The launcher's view of the graph: a monitor node and the arrays the summary is made of.

The monitor collects ``/controller/state`` (and, on the sim clock, ``/object/state``) as
serialized bytes and decodes them once, at the end, taking every field by its name in the
message's ``name`` list; it also keeps what the nodes report on ``/diagnostics`` and the
live parameter changes on ``/parameter_events`` (:class:`~dualarm_ros.launch.events.EventLog`).
The progress line and the summary are in :mod:`dualarm_ros.launch.summary`.
"""

from __future__ import annotations

import time

import numpy as np

from dualarm_sim.analysis.metrics import PAPER_INSTANTS, mse_at_instants
from dualarm_sim.analysis.run_arrays import RunArrays
from dualarm_sim.ticks import step_ns, tick_of

from ..nodes.collector import load_collected
from ..runtime.stamps import stamp_to_ns
from .events import EventLog

class Monitor:
    """A node in the launcher: collects what the graph publishes, for progress and summary.

    Subscriptions are raw (serialized bytes) so the launcher keeps up with 1 kHz in
    lockstep; messages are decoded once, at the end.
    """

    def __init__(self, k: int, lockstep: bool, collect: bool = True):
        """``collect=False``: no 1 kHz subscriptions here; the composed graph process collects
        the states itself (:func:`~dualarm_ros.nodes.collector.collector_node`) and
        :meth:`load` reads them after it stopped."""
        import rclpy
        from rclpy.node import Node

        from ..runtime.parameters import hold_use_sim_time
        from ..runtime.topics import observer_qos

        # Keep all, as the recorder: the equivalence check needs every state, and this process
        # competes for the CPU with the graph (with a keep-last 300 queue, a loaded CI run once
        # missed 91 of 10,000 object states; on the sim clock the graph now waits for it).
        qos = observer_qos()
        self.rclpy = rclpy
        self.k = k
        self.lockstep = lockstep
        # No use_sim_time, even on the sim clock: the monitor reads stamps, never its own
        # clock, and a /clock subscription would add a delivery to this process at every step.
        self.node = Node("run_all_monitor")
        hold_use_sim_time(self.node)
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        # /controller/state holds everything the summary needs (e, e_FI, the commands); the
        # object state is collected on the sim clock only, for the equivalence check. Fewer
        # 1 kHz subscriptions leave the CPU to the graph.
        self.raw = {"object": [], "state": []}
        self.types = {"object": Odometry, "state": JointState}
        self.collecting = collect
        if collect:
            if lockstep:
                self.node.create_subscription(Odometry, "object/state", self.raw["object"].append, qos,
                                              raw=True)
            self.node.create_subscription(JointState, "controller/state", self.raw["state"].append, qos,
                                          raw=True)
        self.diag = {}
        self.log = EventLog()
        self.node.create_subscription(DiagnosticArray, "diagnostics", self.on_diag, 10)
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.qos import qos_profile_parameter_events

        self.node.create_subscription(ParameterEvent, "/parameter_events", self.on_parameter_event,
                                      qos_profile_parameter_events)
        # The nodes' lean loop in a thread: rclpy's executor alone costs ~200 µs per message
        # and, with the graph competing for the CPU, lost part of a 1 kHz stream.
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        import threading

        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        from ..runtime.loop import spin_with_deadlines

        try:
            spin_with_deadlines(self.rclpy, self.executor, [self.node], keep_going=lambda: self.running,
                                shutdown=False, stoppable=False)
        except Exception:
            if self.running and self.rclpy.ok():  # not a shutdown while spinning: say what broke
                import traceback

                traceback.print_exc()

    def close(self) -> None:
        """Stop the executor thread before anything is destroyed (else rcl aborts at exit)."""
        self.running = False
        self.thread.join()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()

    def load(self, path) -> bool:
        """Take the states a :func:`~dualarm_ros.nodes.collector.collector_node` wrote to
        ``path``; False if there is no file (the graph's process did not stop cleanly)."""
        got = load_collected(path)
        if got is None:
            return False
        for key, msgs in got.items():
            self.raw[key] = msgs
        return True

    def on_diag(self, msg) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            self.diag[st.name] = (st.level, st.message, values)
            self.log.status(stamp, st.name, st.level, st.message, values)

    def on_parameter_event(self, msg) -> None:
        """Live changes only: ``new_parameters`` are the declarations of a node starting up."""
        from rclpy.parameter import parameter_value_to_python

        if msg.node == self.node.get_fully_qualified_name():
            return
        for p in msg.changed_parameters:
            self.log.parameter_change(stamp_to_ns(msg.stamp), msg.node, p.name,
                                      parameter_value_to_python(p.value))

    def spin_for(self, seconds: float) -> None:
        time.sleep(seconds)

    def latest(self, key):
        from rclpy.serialization import deserialize_message

        if not self.raw[key]:
            return None
        return deserialize_message(self.raw[key][-1], self.types[key])

    def decode(self, key) -> list:
        from rclpy.serialization import deserialize_message

        t = self.types[key]
        return [deserialize_message(b, t) for b in self.raw[key]]

    def stamped(self, key) -> list:
        """``(stamp_ns, values, names)`` of every message collected on ``key``: the object
        position (x, y) of /object/state (names ``x``, ``y``), the ``position`` entries of
        /controller/state with the message's ``name`` list.

        The graph's own layout is read in place (:mod:`dualarm_ros.runtime.cdr`, about 1.5 us
        a message), anything else decoded in full: ``deserialize_message`` of an Odometry
        costs about 75 us here, which made 0.75 s of a 10 s lockstep run's teardown.
        """
        from rclpy.serialization import deserialize_message

        from ..runtime.cdr import joint_state_template, odometry_template
        from dualarm_sim.names import controller_state_names

        if key == "object":
            tpl = odometry_template("world", "object")
            names = ("x", "y")
            fast = lambda v: (v["x"], v["y"])  # noqa: E731
            slow = lambda m: ((m.pose.pose.position.x, m.pose.pose.position.y), names)  # noqa: E731
        else:
            names = tuple(controller_state_names(self.k))
            tpl = joint_state_template(list(names), ("position",))
            fast = lambda v: v["position"]  # noqa: E731
            slow = lambda m: (tuple(m.position), tuple(m.name))  # noqa: E731
        out = []
        for b in self.raw[key]:
            if tpl.matches(b):
                v = tpl.unpack(b)
                out.append((v["stamp"], fast(v), names))
            else:
                m = deserialize_message(b, self.types[key])
                out.append((stamp_to_ns(m.header.stamp), *slow(m)))
        return out


def plant_sim_time(mon: Monitor) -> float:
    """The plant's time by its own diagnostics (``sim_time_s``; 1 Hz, and at the end of a
    lockstep run), 0 before the first."""
    return float(mon.diag.get("dualarm/plant", (0, "", {}))[2].get("sim_time_s", 0.0))


def plant_time(stamp, epoch_ns: int) -> float:
    """Seconds of plant time of a stamp, on a graph whose plant time 0 is ``epoch_ns``."""
    return (stamp.sec * 1_000_000_000 + stamp.nanosec - epoch_ns) / 1e9


def state_fields(names, k: int) -> tuple[list[int], list[int], list[int]]:
    """Where the tracking error e, the internal-force error e_FI and the commanded torques
    are in a /controller/state ``name`` list of ``k`` arms (by name: the message grew
    fields before, the load estimate after the torques, and may grow again).

    >>> from dualarm_sim.names import controller_state_names
    >>> i_e, i_FI, i_tau = state_fields(controller_state_names(2), 2)
    >>> i_e, i_FI, i_tau
    ([0, 1], [10, 11, 12, 13], [14, 15, 16, 17])
    >>> state_fields(["e_x"], 2)
    Traceback (most recent call last):
    ...
    ValueError: /controller/state has no e_y (its names: e_x)
    """
    from dualarm_sim.names import e_FI_names, tau_names

    where = {n: i for i, n in enumerate(names)}

    def at(wanted):
        missing = [n for n in wanted if n not in where]
        if missing:
            raise ValueError(f"/controller/state has no {', '.join(missing)} (its names: {', '.join(names)})")
        return [where[n] for n in wanted]

    return at(["e_x", "e_y"]), at(e_FI_names(k)), at(tau_names(k))


def collect(mon: Monitor, epoch_ns: int, dt: float, k: int) -> tuple[RunArrays, dict]:
    """The run's arrays on plant ticks (:class:`~dualarm_sim.analysis.run_arrays.RunArrays`, laid out as
    dualarm_sim.simulation.simulator lays them out), and the object states collected on the sim clock
    (``x_all_ticks``, ``x_all``) for the equivalence check.

    Row i is plant tick ``ticks[i]`` (time ``t[i]``): the tracking error e of the state of
    that tick, the torque tau commanded for the period [t, t + dt) that starts there, and
    the internal-force error e_FI of that tick's wrench sample, which the plant takes at
    the start of the period, with the period's torque applied (the controller reports it
    one tick later: its wrench sample is a period old).
    """
    dt_ns = step_ns(dt)
    tick = lambda ns: tick_of(ns, epoch_ns, dt_ns)  # noqa: E731
    x = {tick(ns): xy for ns, xy, _ in mon.stamped("object")}
    e, e_FI, tau = {}, {}, {}
    fields = {}  # the message's name list -> where e, e_FI and tau are in it
    for ns, pos, names in mon.stamped("state"):
        if names not in fields:
            fields[names] = state_fields(names, k)
        i_e, i_FI, i_tau = fields[names]
        kk = tick(ns)
        e[kk] = tuple(pos[i] for i in i_e)
        e_FI[kk - 1] = tuple(pos[i] for i in i_FI)  # measured sample of tick kk - 1
        tau[kk] = tuple(pos[i] for i in i_tau)  # commanded for [t, t + dt)
    ticks = sorted(set(e) & set(e_FI) & set(tau))
    n = len(ticks)
    arrays = RunArrays(ticks=np.array(ticks, dtype=np.int64), t=np.array([kk * dt for kk in ticks]),
                       e=np.array([e[kk] for kk in ticks]).reshape(n, 2),
                       e_FI=np.array([e_FI[kk] for kk in ticks]).reshape(n, 2 * k),
                       tau=np.array([tau[kk] for kk in ticks]).reshape(n, k, 2))
    return arrays, {"x_all_ticks": np.array(sorted(x)), "x_all": np.array([x[kk] for kk in sorted(x)])}


#: A restarted controller's pause in the controller-state stream is longer than this (s of
#: plant time; a new process takes about a second), looked for from this long before the
#: monitor noticed the death (s).
DEATH_GAP_S = 0.1


DEATH_LOOKBACK_S = 0.5


#: |e| below which tracking counts as recovered after a restart (m).
RECOVERED_M = 1e-3


def recovery(ev: dict, arrays: RunArrays, dt: float) -> dict:
    """Add to a restart event: when commands resumed and when tracking recovered (plant time).

    The gap is found in the controller-state stream: the first pause longer than
    :data:`DEATH_GAP_S` from shortly before the death was noticed (``died_at_s`` is the
    monitor's plant time then, which can lag the controller's last ticks by tens of ms),
    its last tick before and first tick after, and the first tick from then on after which
    |e| stays below :data:`RECOVERED_M` for 0.1 s.
    """
    ev = dict(ev)
    t, e = arrays.t, arrays.e
    if t.size < 2:
        return ev
    start = int(np.searchsorted(t, ev["died_at_s"] - DEATH_LOOKBACK_S))
    big = np.nonzero(np.diff(t[start:]) > DEATH_GAP_S)[0]
    if not big.size:
        return ev
    j = start + int(big[0])
    t_last = float(t[j])
    i0 = j + 1
    ev["last_command_s"] = t_last
    ev["commanding_again_after_s"] = float(t[i0] - t_last)
    bad = np.hypot(e[:, 0], e[:, 1]) >= RECOVERED_M
    hold = int(round(0.1 / dt))
    for i in range(i0, t.size - hold):
        if not bad[i:i + hold].any():
            ev["recovery_time_s"] = float(t[i] - t_last)
            break
    return ev


#: Ticks right after a late or held one that still count as disturbed by it. The
#: controller's internal-force feed-forward corrects with the model error of the previous
#: sample (the wrench measured minus the one predicted for the command it sent), so a
#: period that ran on a held command corrupts the next command as well. Measured over
#: two 30 s wall-clock runs (564 and 2567 late ticks): RMS e_FI 0.021 N on the late tick
#: itself, 0.09 N on the next, 0.03 N two after, back to the 0.008 N of the rest by five
#: after; the spikes of the tick after are the largest (0.33 N max against 0.23 N).
LATE_AFTERMATH_TICKS = 1


#: A paper instant (:data:`dualarm_sim.analysis.metrics.PAPER_INSTANTS`) this soon after a period
#: in the safe hold (s of plant time) is left out of the in-time MSE: the hold lets the
#: object drift, and tracking takes a while to come back. Measured: after a 16 ms hold at
#: t = 0.84 s, |e| peaked at 1.4 mm 50 ms later, 0.1 mm after 0.5 s and the usual 0.03 mm
#: after 1 s; that hold alone made the run's MSE 6.3e-8 (at t = 1 s). The instants are
#: 3 s apart, so a hold shorter than 1 s costs at most one.
HOLD_RECOVERY_S = 2.0


def in_time_mask(ticks, late_ticks, hold_ticks, after: int = LATE_AFTERMATH_TICKS) -> np.ndarray:
    """Which of ``ticks`` count as commanded in time: neither the period itself nor any of
    the ``after`` periods before it ran on a late (older, held) command or in the safe hold.

    >>> in_time_mask([3, 4, 5, 6, 7, 9], late_ticks=[4], hold_ticks=[8]).tolist()
    [True, False, False, True, True, False]
    """
    ticks = np.asarray(ticks, dtype=np.int64)
    bad = np.union1d(np.asarray(late_ticks, dtype=np.int64), np.asarray(hold_ticks, dtype=np.int64))
    disturbed = np.unique(np.concatenate([bad + j for j in range(after + 1)])) if bad.size else bad
    return ~np.isin(ticks, disturbed)


def _rms_max(v) -> tuple[float, float]:
    v = np.asarray(v)
    if not v.size:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(v ** 2))), float(np.max(np.abs(v)))


def command_timing(arrays: RunArrays, plant_timing: dict, dt: float, t0: float = 1.0) -> dict:
    """The figures that a late command or the safe hold spoils, over the ticks they did not.

    ``plant_timing`` is the plant's timing file (``run_all --timing``): its
    ``late_command_ticks`` (periods that ran on an older command, the answer to their
    state being late) and ``hold_ticks`` (periods in the safe hold). The internal-force
    error from ``t0`` on (s, as :func:`dualarm_sim.analysis.metrics.internal_force_error`) is split
    by :func:`in_time_mask` into the ticks commanded in time and the others; the MSE at
    the paper's instants is taken over the instants no hold came before within
    :data:`HOLD_RECOVERY_S`. The counts of late and held ticks are the plant's over the run's
    ticks (:func:`dualarm_ros.launch.summary.timing_of_the_run`).
    """
    late = np.asarray(plant_timing.get("late_command_ticks", []), dtype=np.int64)
    hold = np.asarray(plant_timing.get("hold_ticks", []), dtype=np.int64)
    ticks, t, e_FI = arrays.ticks, arrays.t, arrays.e_FI
    keep = t >= t0 - 1e-9
    ok = in_time_mask(ticks, late, hold)
    rms_in, max_in = _rms_max(e_FI[keep & ok])
    rms_late, max_late = _rms_max(e_FI[keep & ~ok])
    t_hold = hold * dt
    instants = [w for w in PAPER_INSTANTS if t.size and w <= t[-1] + 1e-9]
    after_hold = [w for w in instants if np.any((t_hold <= w + 1e-9) & (t_hold >= w - HOLD_RECOVERY_S - 1e-9))]
    kept = [w for w in instants if w not in after_hold]
    # A safe hold is a run of consecutive held ticks: one warning in the plant's log each.
    hs = np.sort(hold)
    starts = hs[np.r_[True, np.diff(hs) != 1]] if hs.size else hs
    return {"late_command_ticks": int(late.size), "hold_ticks": int(hold.size), "safe_holds": int(starts.size),
            "safe_hold_starts_s": [round(float(k) * dt, 6) for k in starts],
            "in_time_ticks": int(np.count_nonzero(keep & ok)),
            "internal_force_error_in_time_rms_N": rms_in, "internal_force_error_in_time_max_N": max_in,
            "late_affected_ticks": int(np.count_nonzero(keep & ~ok)),
            "internal_force_error_late_rms_N": rms_late, "internal_force_error_late_max_N": max_late,
            "mse_in_time": mse_at_instants(t, arrays.e, kept), "mse_instants_in_time": len(kept),
            "mse_instants_after_hold": after_hold}


def load_plant_timing(timing_dir, written_after_ns: int) -> dict | None:
    """The plant's timing file in ``timing_dir``, if this run wrote it (newer than
    ``written_after_ns``, wall ns): it is written when the plant exits."""
    if timing_dir is None:
        return None
    from pathlib import Path

    path = Path(timing_dir) / "plant.npz"
    if not path.exists() or path.stat().st_mtime_ns < written_after_ns:
        return None
    with np.load(path) as f:
        return {k: f[k] for k in f.files}
