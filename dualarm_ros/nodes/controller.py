"""The controller node: the library's controller at 1 kHz, fed by the plant and the reference.

``python -m dualarm_ros.nodes.controller --ros-args -p scenario:=paper [-p lockstep:=true]``

Subscribes to ``/joint_states``, ``/arm<i>/wrench``, ``/reference/trajectory`` and
``/reference/internal_force``; publishes

- ``/joint_commands`` (sensor_msgs/JointState, effort): header.stamp is the stamp of the
  state the command answers, so the plant can measure latency and run lockstep;
- ``/effort_controller/commands`` (std_msgs/Float64MultiArray), the ros2_control
  convention, if ``graph.publish_multiarray``;
- ``/controller/state`` (sensor_msgs/JointState used as a stamped named vector: the
  ``position`` field holds e, s, F_hat, tau_a, x_d and the measured internal-force error
  e_FI under the names listed in ``name``);
- ``/diagnostics``: loop rate, period error, compute time, overruns, input rejected.

Timing. The object state is computed from the joint encoders
(:func:`dualarm_sim.sensing.object_state_from_joints`) and the reference is sampled **at
the state's stamp**, never at the tick time, so state and reference are always paired.
States and wrench samples are kept by tick and paired as offline
(:class:`dualarm_sim.inputs.InputBuffer`: the wrench sample of tick k -
``sim.wrench_delay_steps``); the reference windows are gathered by
:class:`dualarm_sim.inputs.StreamedReference`.
With the wall clock a drift-free deadline loop ticks ``graph.controller_phase`` after each
plant period starts; in lockstep the controller computes as soon as the state, the wrench
sample it needs and the reference for that time have all arrived. When no new state has
arrived for ``graph.state_timeout`` it stops commanding and reports ERROR.
Refused and counted, besides malformed input: samples stamped over ``graph.state_timeout``
ahead, reference windows wholly past or too far ahead, torques the plant would refuse.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from dualarm_sim.controller import Measurement, controller_params, make_controller
from dualarm_sim.errors import DualarmError
from dualarm_sim.inputs import DUPLICATE, STALE, InputBuffer, StreamedReference
from dualarm_sim.sensing import object_state_from_joints
from rclpy.serialization import deserialize_message

from ..runtime.cdr import float64_multiarray_template, joint_state_template, wrench_template

from ..runtime.diagnostics import Counter, finite, loop_stats_steps, sent_counts, status_message
from ..runtime.idle import IdleWork, log_later, log_startup
from ..runtime.loop import DeadlineLoop
from ..runtime.parameters import ScenarioParameters
from ..runtime.sources import SOURCE_TIMEOUT_S, SourceGate, declare_follow
from ..runtime.process import run_node
from ..runtime.stamps import NS_PER_S, stamp_to_ns, step_ns, tick_of
from .reference_windows import WindowRefused, internal_force_window, trajectory_window
from ..runtime.timing import declare_timing_file, write_timing
from ..runtime.rcl import publish_waiting, raw_publish
from ..runtime.topics import (MATCH_SETTLE_S, QOS_STREAM, controller_state_names,
                              internal_force_names, joint_names, qos_reference, stream_qos)



class ControllerNode(Node):
    def __init__(self, intra=None):
        """``intra``: the composed graph's :class:`~dualarm_ros.runtime.intra.IntraProcess`;
        states, wrenches and reference windows then come from the nodes beside it, by call,
        and each is answered at once, with no deadline loop of its own."""
        super().__init__("controller")
        self.intra = intra
        self.params = ScenarioParameters(self, dynamic_sections=("controller", "baseline"),
                                         on_change=self.on_params)
        sc = self.scenario = self.params.scenario
        self.declare_parameter("lockstep", False, ParameterDescriptor(
            description="compute as soon as state, wrench and reference for a tick are in "
                        "(sim clock), instead of on the wall-clock deadline loop", read_only=True))
        self.declare_parameter("epoch_ns", 0, ParameterDescriptor(
            description="wall time (ns) of plant time 0, the same for every node (run_all passes "
                        "it); 0 = take the first state received as plant time 0, which is right "
                        "only when the controller starts before the plant", read_only=True))
        self.declare_parameter("observers", 0, ParameterDescriptor(
            description="lockstep: answer the first state only once controller/state has this "
                        "many subscribers and joint_commands the plant plus the recorder, as "
                        "this node's own writers see them (run_all counts its monitor and "
                        "recorder), so no one misses the start", read_only=True))
        self.lockstep = self.get_parameter("lockstep").value
        self.observers = self.get_parameter("observers").value
        self.outputs_ready = not self.lockstep or self.observers == 0
        self.outputs_matched_since = None
        self.ctrl = make_controller(sc, compiled=sc.graph.compiled_kernels)
        self.model = self.ctrl.model
        try:
            self.model.warm_up()  # kernels loaded now, not in the first ticks
        except DualarmError:
            pass  # a reference point the arms cannot hold: the first tick loads them instead
        self.k_arms = self.model.k
        self.names = joint_names(self.k_arms)
        self.name_index = {n: i for i, n in enumerate(self.names)}
        self.dt = sc.sim.dt
        self.dt_ns = step_ns(self.dt)
        self.n_steps = int(round(sc.sim.duration / self.dt))
        self.epoch_ns = 0 if self.lockstep else self.get_parameter("epoch_ns").value
        self.epoch_known = self.lockstep or self.epoch_ns != 0
        g = sc.graph  # how far ahead (ticks) an input may be stamped, the most a torque may be
        self.sample_ahead, self.max_tau = -(-step_ns(g.state_timeout) // self.dt_ns), g.max_command_torque
        self.window_ahead = max(2, round(g.reference_horizon / self.dt)) + max(1, round(g.reference_period / self.dt))

        # States (k, (qs, qds, stamp)) and wrench samples by tick, paired as offline; the
        # state's age here is the real transport's, so no state delay is added.
        self.inputs = InputBuffer(self.k_arms, sc.sim.wrench_delay_steps, 0, keep=64)
        self.reference = StreamedReference(self.dt)
        self.k_done = -1
        self.lock = threading.Lock()
        self.rejected = Counter()
        self.status_level = DiagnosticStatus.OK
        self.status_msg = "waiting for state"
        self.stale = False

        # Loop statistics (reported on /diagnostics and by the benchmark).
        self.timing_file = declare_timing_file(self)
        n_keep = int(round(sc.sim.duration / self.dt)) + 2000 if self.timing_file else 20000
        self.tick_wall = deque(maxlen=n_keep)
        self.compute_ns = deque(maxlen=n_keep)
        self.state_age_ns = deque(maxlen=n_keep)
        self.state_arrival_ns = deque(maxlen=n_keep)  # wall clock: receipt minus the state's stamp
        self.ref_age_ns = deque(maxlen=n_keep)        # wall clock: tick minus receipt of the newest window
        self.ref_lead_ns = deque(maxlen=n_keep)       # how far ahead of the state the reference reaches
        self.traj_received_ns = 0
        self.states_sent = 0
        self.arr_sent = 0
        self.ticks = 0
        self.commands = 0
        self.overruns = 0
        self.no_reference = 0
        self.state_late = 0
        self.state_rx_ns = 0     # wall time the newest state arrived
        self.late_answered = 0   # late states answered after the pass that brought them (after_drain)
        self.pending = None      # wall clock: the tick that opened and waits for its state

        # Pre-serialized outputs (cdr.py): the hot path writes numbers into fixed bytes.
        self.cmd_tpl = joint_state_template(self.names, ("effort",))
        self.cmd_arr_tpl = float64_multiarray_template(len(self.names))
        self.state_tpl = joint_state_template(controller_state_names(self.k_arms), ("position",))
        self.state_every = sc.graph.controller_state_every

        # The 1 kHz inputs arrive serialized; the plant's layout is read in place (cdr.py).
        self.js_tpl = joint_state_template(self.names, ("position", "velocity", "effort"))
        self.w_tpl = wrench_template("world")
        self.idle = IdleWork()
        self.source_gates = {}
        if intra is not None:
            intra.controller = self  # inputs by call (runtime/intra.py): no subscriptions
        else:
            self._subscribe_inputs(sc)
        qos = stream_qos(self.lockstep)  # keep all on the sim clock: no observer loses a tick
        self.pub_cmd = self.create_publisher(JointState, "joint_commands", qos)
        self.pub_arr = (self.create_publisher(Float64MultiArray, "effort_controller/commands", qos)
                        if sc.graph.publish_multiarray else None)
        self.pub_state = self.create_publisher(JointState, "controller/state", qos)
        if self.lockstep:  # a full keep-all queue makes publish wait, not fail
            for pub in (self.pub_cmd, self.pub_arr, self.pub_state):
                if pub is not None:
                    publish_waiting(pub, self.context)
        # The hot path: one precompiled struct per message, rclpy's raw publish (cdr.py, rcl.py).
        self.pack_cmd, self.send_cmd = self.cmd_tpl.packer("effort"), raw_publish(self.pub_cmd)
        self.pack_state, self.send_state = self.state_tpl.packer("position"), raw_publish(self.pub_state)
        if self.pub_arr is not None:
            self.pack_arr, self.send_arr = self.cmd_arr_tpl.packer("data", stamp=None), raw_publish(self.pub_arr)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_timer(1.0, lambda: self.idle.add(self.diagnostics_steps, "diagnostics"),
                          clock=rclpy.clock.Clock())
        self.loop = None
        if not self.lockstep and self.epoch_known and intra is None:
            self._start_loop()
        log_startup(self, f"controller: {sc.method}, {self.k_arms} arms, internal force "
                               f"'{sc.controller.internal_force}', "
                               f"{'lockstep' if self.lockstep else 'wall-clock deadline loop'}")

    def _subscribe_inputs(self, sc) -> None:
        """The 1 kHz inputs and the reference windows, each behind its source gate."""
        plant_subs = [self.create_subscription(JointState, "joint_states", self.on_state_raw, QOS_STREAM, raw=True)]
        for i in range(self.k_arms):
            plant_subs.append(self.create_subscription(WrenchStamped, f"arm{i + 1}/wrench",
                                                       lambda m, i=i: self.on_wrench_raw(i, m), QOS_STREAM, raw=True))
        qos_ref = qos_reference(sc.graph)
        # Reference windows come 0.2 s ahead: taken as bytes, decoded as idle work (a
        # window's decode costs ~0.3 ms, which at the wrong moment delayed a tick).
        ref_subs = [self.create_subscription(JointTrajectory, "reference/trajectory",
                                             lambda b: self._defer(b, self.on_trajectory), qos_ref, raw=True),
                    self.create_subscription(JointTrajectory, "reference/internal_force",
                                             lambda b: self._defer(b, self.on_force_ref), qos_ref, raw=True)]
        # One plant's states and wrenches, one reference (sources.py).
        self.source_gates = {}
        for group, what, subs in (("plant", "states and wrenches", plant_subs),
                                  ("reference", "reference windows", ref_subs)):
            gate = SourceGate(self, group, what, [sub.topic_name for sub in subs], self.rejected, SOURCE_TIMEOUT_S,
                              declare_follow(self, group))
            self.source_gates.update({sub: gate for sub in subs})

    def _start_loop(self) -> None:
        phase = step_ns(self.scenario.graph.controller_phase)
        self.loop = DeadlineLoop(self.epoch_ns, self.dt_ns, phase, self.wall_tick, "controller")

    def on_params(self, sc) -> None:
        """Run-time gain changes: validated by the schema, applied at the next tick."""
        with self.lock:
            self.scenario = sc
            self.ctrl.set_params(controller_params(sc))
        self.get_logger().info("parameters changed at run time")

    # -------------------------------------------------------------- inputs
    def _tick_of_ns(self, ns: int) -> int:
        return tick_of(ns, self.epoch_ns, self.dt_ns)

    def _ahead(self, k: int, margin: int) -> bool:
        """Whether tick k is over ``margin`` ahead of the present: now's tick (or the newest
        computed, if later); in lockstep, none before a state, then the newest state's plus the
        wall time since (a plant without commands steps on at about real time)."""
        if not self.lockstep:
            return self.epoch_known and k > max(self._tick_of_ns(time.time_ns()), self.k_done) + margin
        st = self.inputs.newest_state
        return st is not None and k > st[0] + (time.time_ns() - self.state_rx_ns) // self.dt_ns + margin

    def on_state_raw(self, data: bytes) -> None:
        """/joint_states, serialized: the plant's own layout is read in place (cdr.py)."""
        if self.js_tpl.matches(data):
            v = self.js_tpl.unpack(data)
            pos, vel = v["position"], v["velocity"]
            if not (finite(pos) and finite(vel)):
                self.rejected.add("NaN or Inf in joint_states")
                return
            self._store_state(v["stamp"], pos, vel)
            return
        try:
            msg = deserialize_message(data, JointState)
        except Exception:
            self.rejected.add("undecodable message on joint_states")
            return
        self.on_state(msg)

    def on_state(self, msg: JointState) -> None:
        """Any other JointState layout: names in any order, fully checked."""
        n = len(self.names)
        if len(msg.name) != n or len(msg.position) != n or len(msg.velocity) != n:
            self.rejected.add("wrong array lengths in joint_states")
            return
        pos, vel, seen = [0.0] * n, [0.0] * n, 0  # seen: a bit per joint
        for name, p, v in zip(msg.name, msg.position, msg.velocity):
            i = self.name_index.get(name)
            if i is None:
                self.rejected.add("unknown joint name in joint_states")
                return
            pos[i], vel[i] = p, v
            seen |= 1 << i
        if seen != (1 << n) - 1:  # n known names: one came twice
            self.rejected.add("duplicate joint name in joint_states")
            return
        if not (finite(pos) and finite(vel)):
            self.rejected.add("NaN or Inf in joint_states")
            return
        self._store_state(stamp_to_ns(msg.header.stamp), pos, vel)

    def _store_state(self, stamp: int, pos, vel) -> None:
        if not self.epoch_known:
            # Standalone on the wall clock: the first state is tick 0.
            self.epoch_ns = stamp
            self.epoch_known = True
            self._start_loop()
        k = self._tick_of_ns(stamp)
        if self._ahead(k, self.sample_ahead):  # taken, it would make every on-time state stale
            self.rejected.add("future stamp in joint_states")
            return
        qs = [(pos[2 * i], pos[2 * i + 1]) for i in range(self.k_arms)]
        qds = [(vel[2 * i], vel[2 * i + 1]) for i in range(self.k_arms)]
        added = self.inputs.add_state(k, (qs, qds, stamp))
        if added == DUPLICATE:
            # The same state offered again (lockstep start-up): not an error, and the moment
            # to see whether every observer has matched by now.
            if not self.outputs_ready:
                self.try_lockstep()
            return
        if added == STALE:
            self.rejected.add("stale stamp in joint_states")
            return
        self.state_rx_ns = time.time_ns()
        if self.lockstep:
            self.try_lockstep()
            return
        self.state_arrival_ns.append(time.time_ns() - stamp)
        if self.pending is not None and self.inputs.ready(self.pending):
            self.run_tick(time.time_ns())

    def take_intra(self, stamp_w: int, forces, stamp: int, pos, vel) -> None:
        """The plant of this process published its wrench samples and state k (runtime/intra.py):
        stored as the topics' would be, and tick k computed at once (the plant integrates
        period k with the answer)."""
        now = time.time_ns()
        self.tick_wall.append(now)  # the tick opens with the plant's (rate and period error)
        self.ticks += 1
        for i, (fx, fy) in enumerate(forces):
            self._store_wrench(i, stamp_w, fx, fy)
        self.pending = self._tick_of_ns(stamp)
        self._store_state(stamp, pos, vel)

    def on_wrench_raw(self, i: int, data: bytes) -> None:
        if self.w_tpl.matches(data):
            v = self.w_tpl.unpack(data)
            if not finite((v["fx"], v["fy"])):
                self.rejected.add("NaN or Inf in wrench")
                return
            self._store_wrench(i, v["stamp"], v["fx"], v["fy"])
            return
        try:
            msg = deserialize_message(data, WrenchStamped)
        except Exception:
            self.rejected.add("undecodable message on wrench")
            return
        f = msg.wrench.force
        if not finite((f.x, f.y, f.z)):
            self.rejected.add("NaN or Inf in wrench")
            return
        self._store_wrench(i, stamp_to_ns(msg.header.stamp), f.x, f.y)

    def _store_wrench(self, i: int, stamp: int, fx: float, fy: float) -> None:
        if not self.epoch_known:
            return
        if self._ahead(k := self._tick_of_ns(stamp), self.sample_ahead):
            self.rejected.add("future stamp in wrench")
            return
        added = self.inputs.add_wrench(i, k, (fx, fy))
        if added == DUPLICATE:
            return  # offered again
        if added == STALE:
            self.rejected.add("stale stamp in wrench")
            return
        if self.lockstep:
            self.try_lockstep()
        elif self.pending is not None and self.inputs.ready(self.pending):
            self.run_tick(time.time_ns())

    def _defer(self, data: bytes, handler) -> None:
        """Decode a reference window and hand it to ``handler``, as two steps of idle work."""
        def job():
            try:
                msg = deserialize_message(data, JointTrajectory)
            except Exception:  # bytes that do not decode: rejected and counted, as in _drain
                self.rejected.add("undecodable reference window")
                return
            yield
            handler(msg)

        self.idle.add(job)

    def _reference_for(self, k: int) -> bool:
        """Whether the reference (trajectory and F_Id) covers tick k. If not and idle work
        still holds windows, they are applied now and it is asked again."""
        t = k * self.dt
        if self.reference.covers(t):
            return True
        if not self.idle.jobs:
            return False
        self.idle.run_all()
        return self.reference.covers(t)

    def on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            first, knots = trajectory_window(msg, self.epoch_ns, self.dt_ns)
        except WindowRefused as e:
            self.rejected.add(str(e))
            return
        if first is None or not self._window_in_time(first, first + len(knots) - 1):
            return
        with self.lock:
            self.reference.add_trajectory(first, knots)
        self.traj_received_ns = time.time_ns()
        if self.lockstep:
            self.try_lockstep()

    def take_reference_intra(self, first: int, knots, forces) -> None:
        """A window from the reference of this process (runtime/intra.py), decoded already;
        merged under the same rules as one from the topics."""
        if knots and self._window_in_time(first, first + len(knots) - 1):
            with self.lock:
                self.reference.add_trajectory(first, knots)
            self.traj_received_ns = time.time_ns()
        if forces and self._window_in_time(forces[0][0], forces[-1][0]):
            with self.lock:
                self.reference.add_internal_force(forces, self.k_done)

    def on_force_ref(self, msg: JointTrajectory) -> None:
        try:
            entries = internal_force_window(msg, internal_force_names(self.k_arms), self.epoch_ns, self.dt_ns)
        except WindowRefused as e:
            self.rejected.add(str(e))
            return
        if not entries or not self._window_in_time(entries[0][0], entries[-1][0]):
            return
        with self.lock:
            # Newer windows replace what they cover; points superseded 2 s before the
            # newest tick computed go.
            self.reference.add_internal_force(entries, self.k_done)
        if self.lockstep:
            self.try_lockstep()

    def _window_in_time(self, first: int, last: int) -> bool:
        """Merge a window of ticks first..last? Not one wholly past or far ahead: counted, as merged
        it would replace the knots held for the ticks to come."""
        reason = ("stale reference window" if last <= self.k_done else "reference window too far ahead"
                  if self._ahead(first, self.window_ahead) else None)
        if reason:
            self.rejected.add(reason)
        return not reason

    # ---------------------------------------------------------------- ticks
    def compute(self, k: int, qs, qds, F_e, stamp_ns: int, now_ns: int) -> bool:
        t = k * self.dt
        ref = self.reference.sample(t)  # at the state's time
        x_d = ref.x
        x, xd = object_state_from_joints(self.model, qs, qds)
        meas = Measurement(t, x, xd, qs, qds, F_e)
        t0 = time.perf_counter_ns()
        taus = self.ctrl.update(t, self.dt, meas, ref)
        self.compute_ns.append(time.perf_counter_ns() - t0)
        flat = [v for tau in taus for v in tau]
        if not finite(flat) or max(flat) > self.max_tau or min(flat) < -self.max_tau:  # the plant would refuse it
            why = "non-finite torque computed" if not finite(flat) else "torque out of range computed"
            self._refuse(k, why, f"{why}; controller memory reset", True)
            return False
        self.send_cmd(self.pack_cmd(stamp_ns, flat))
        if self.intra is not None:
            self.intra.command(stamp_ns, taus)
        if self.pub_arr is not None:
            self.send_arr(self.pack_arr(None, flat))
            self.arr_sent += 1
        self.commands += 1
        self.k_done = k
        if k % self.state_every == 0:
            o = self.ctrl.out
            data = self.pack_state(stamp_ns, (
                o.e[0], o.e[1], o.s[0], o.s[1], o.F_hat[0], o.F_hat[1],
                o.tau_a[0], o.tau_a[1], x_d[0], x_d[1], *o.e_FI, *flat, *self.ctrl.state.load_hat))
            self.send_state(data)
            if self.intra is not None:
                self.intra.collect("state", data)
            self.states_sent += 1
        if not self.lockstep:
            self.state_age_ns.append(now_ns - stamp_ns)
            self.ref_age_ns.append(now_ns - self.traj_received_ns)
            self.ref_lead_ns.append(int((self.reference.covered_until - t) * NS_PER_S))
        return True

    def _refuse(self, k: int, reason: str, detail: str, reset: bool) -> None:
        """Tick k is not commanded (the plant's watchdog covers it); counted under ``reason``."""
        if reset:  # the memory that made it may be what fails (a NaN estimate, weights far out)
            self.ctrl.reset()
        self.k_done = k
        self.rejected.add(reason)
        self._set_status(DiagnosticStatus.WARN, f"tick {k} not commanded: {detail}")

    def _safe_compute(self, k, qs, qds, F_e, stamp_ns, now_ns) -> bool:
        """compute(), with a state the model cannot use (singular, unreachable, numbers its
        arithmetic cannot take) rejected and counted instead of stopping the node."""
        try:
            with self.lock:
                return self.compute(k, qs, qds, F_e, stamp_ns, now_ns)
        except (DualarmError, ArithmeticError, ValueError) as err:  # the last two may stop an update part-way
            self._refuse(k, "state the model cannot use", f"state refused by the model: {err}",
                         not isinstance(err, DualarmError))
            return False

    def _outputs_matched(self) -> bool:
        """Lockstep start: our own writers must see every observer (for MATCH_SETTLE_S).

        The plant checks the graph, but discovery is per process: a monitor the plant has
        seen may not have matched this node's writers yet (measured: run_all's monitor
        missing the first 3-4 s of /controller/state until the next participant
        announcement). Checked on each offer of state 0 (every topics.REOFFER_S).
        """
        if (self.pub_state.get_subscription_count() >= self.observers
                and self.pub_cmd.get_subscription_count() >= max(1, self.observers)):
            now = time.monotonic()
            if self.outputs_matched_since is None:
                self.outputs_matched_since = now
            self.outputs_ready = now - self.outputs_matched_since >= MATCH_SETTLE_S
        else:
            self.outputs_matched_since = None
        return self.outputs_ready

    def try_lockstep(self) -> None:
        st = self.inputs.newest_state
        if st is None or st[0] <= self.k_done:
            return
        if not self.outputs_ready and not self._outputs_matched():
            return
        k, (qs, qds, stamp_ns) = st
        F_e = self.inputs.wrench_for(k, exact=True)
        if F_e is None or not self._reference_for(k):
            return
        if k <= self.k_done:  # computed already, from a window _reference_for just applied
            return
        now = time.time_ns()
        self.tick_wall.append(now)
        self.ticks += 1
        if not self._safe_compute(k, qs, qds, F_e, stamp_ns, now):
            return
        self._set_status(DiagnosticStatus.OK, "running (lockstep)")
        if k == self.n_steps:  # the plant's last state: report the final counts (recorders compare them)
            self.publish_diagnostics()

    def wall_tick(self, k_tick: int, now_ns: int) -> None:
        """Tick ``k_tick`` opens: compute now if state k_tick is in, else as soon as it arrives.

        A tick whose state never came before the next one opened is counted as
        ``state_late`` (the plant then holds the previous command).
        """
        self.tick_wall.append(now_ns)
        self.ticks += 1
        if self.pending is not None:
            # The last tick's inputs never all came: answer what is there, late.
            self.state_late += 1
            st = self.inputs.newest_state
            if st is not None and st[0] > self.k_done:
                self.run_tick(now_ns)
        self.pending = k_tick
        if self.inputs.newest_state is None:
            return
        # Stale means no new state for a while (the plant is gone or cut off), by arrival,
        # not by stamp: a plant catching up after a stall sends states with old stamps,
        # one by one, and waits for their answers.
        age = now_ns - self.state_rx_ns
        if age > self.scenario.graph.state_timeout * NS_PER_S:
            self.pending = None
            if not self.stale:
                self.stale = True
                log_later(self, "error", f"no new state for {age / 1e6:.1f} ms (> graph.state_timeout): "
                                        "stopped commanding")
            self._set_status(DiagnosticStatus.ERROR, f"stale state (none new for {age / 1e6:.0f} ms): "
                                                     "not commanding")
            return
        if self.stale:
            self.stale = False
            log_later(self, "info", "fresh state again: commanding")
        if self.inputs.ready(k_tick):  # state k_tick (or newer) and the wrench it pairs with
            self.run_tick(now_ns)

    def after_drain(self) -> None:
        """After a pass over the inputs: answer a state whose tick has passed, if it is new.

        Such a state is late: a newer tick is pending. After the machine stalled, the plant
        catches up by publishing the missed states one by one and waiting briefly for each
        answer (plant ``catch_up_hold``), so answering them, in turn, keeps the loop closed
        through the catch-up. Only the newest state of a pass is answered, so a backlog
        (this process stalled alone) costs one computation per pass, not one per state.
        """
        st, pending = self.inputs.newest_state, self.pending
        if (pending is None or st is None or st[0] >= pending or st[0] <= self.k_done
                or self.lockstep or not self.inputs.ready(st[0])):
            return
        self.late_answered += 1
        self.run_tick(time.time_ns(), keep_pending=True)

    def run_tick(self, now_ns: int, keep_pending: bool = False) -> None:
        """Compute and publish the command for the newest state (the pending tick's, or with
        ``keep_pending`` a late one, the pending tick still waiting for its own)."""
        if not keep_pending:
            self.pending = None
        k, (qs, qds, stamp_ns) = self.inputs.newest_state
        if k <= self.k_done:
            return
        F_e = self.inputs.wrench_for(k, exact=False)
        if F_e is None or not self._reference_for(k):
            self.no_reference += 1
            self._set_status(DiagnosticStatus.WARN, "waiting for wrench or reference")
            return
        if not self._safe_compute(k, qs, qds, F_e, stamp_ns, now_ns):
            return
        cost = time.time_ns() - now_ns
        if cost > self.dt_ns:
            self.overruns += 1
        self._set_status(DiagnosticStatus.OK, "running")

    def _set_status(self, level, msg: str) -> None:
        self.status_level, self.status_msg = level, msg

    # ----------------------------------------------------------- diagnostics
    def publish_diagnostics(self) -> None:
        """Publish the diagnostics now (the final counts); the 1 Hz ones go through idle work."""
        for _ in self.diagnostics_steps():
            pass

    def diagnostics_steps(self):
        """The diagnostics in steps of at most ~0.2 ms each (a generator for :class:`IdleWork`)."""
        stats = None
        for stats in loop_stats_steps(self.tick_wall, self.dt_ns, compute=self.compute_ns,
                                      state_age=self.state_age_ns, state_arrival=self.state_arrival_ns):
            yield
        st = DiagnosticStatus(name="dualarm/controller", hardware_id="dualarm_sim",
                              level=self.status_level, message=self.status_msg)
        values = {k: f"{v:.4f}" for k, v in stats.items()}
        values.update({"ticks": str(self.ticks), "commands": str(self.commands),
                       "last_tick": str(self.k_done), "overruns": str(self.overruns),
                       "missed_ticks": str(self.loop.missed if self.loop else 0),
                       "skipped_no_reference_or_wrench": str(self.no_reference),
                       "stale_wrench": str(self.inputs.stale_wrench), "state_late": str(self.state_late),
                       "late_states_answered": str(self.late_answered),
                       "input_rejected": str(self.rejected.total)})
        o = getattr(self.ctrl, "out", None)
        if o is not None and self.commands:  # the newest tick's figures (run_all's progress line)
            values["tracking_error_m"] = f"{math.hypot(o.e[0], o.e[1]):.6e}"
            values["internal_force_error_max_N"] = f"{max((abs(v) for v in o.e_FI), default=float('nan')):.6e}"
        values.update(sent_counts([(self.pub_cmd, self.commands), (self.pub_state, self.states_sent)]
                                  + ([(self.pub_arr, self.arr_sent)] if self.pub_arr else [])))
        for gate in set(self.source_gates.values()):
            values.update(gate.diagnostics())
        yield
        msg = status_message(self, st, values, self.rejected)
        yield
        self.pub_diag.publish(msg)

    def stop(self) -> None:
        if self.loop is not None:
            self.loop.stop()
        write_timing(self.timing_file, {
            "tick_wall_ns": self.tick_wall, "compute_ns": self.compute_ns, "state_age_ns": self.state_age_ns,
            "state_arrival_ns": self.state_arrival_ns, "ref_age_ns": self.ref_age_ns,
            "ref_lead_ns": self.ref_lead_ns, "ticks": [self.ticks], "commands_sent": [self.commands],
            "states_sent": [self.states_sent], "missed_ticks": [self.loop.missed if self.loop else 0],
            "state_late": [self.state_late], "late_states_answered": [self.late_answered], "input_rejected": [self.rejected.total]})


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
