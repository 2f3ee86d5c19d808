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
(:func:`dualarm_sim.model.sensing.object_state_from_joints`) and the reference is sampled **at
the state's stamp**, never at the tick time, so state and reference are always paired.
States and wrench samples are kept by tick and paired as offline
(:class:`dualarm_sim.simulation.inputs.InputBuffer`: the wrench sample of tick k -
``sim.wrench_delay_steps``); the reference windows are gathered by
:class:`~dualarm_ros.nodes.reference_inbox.ReferenceInbox`.
With the wall clock a drift-free deadline loop ticks ``graph.controller_phase`` after each
plant period starts; in lockstep the controller computes as soon as the state, the wrench
sample it needs and the reference for that time have all arrived. When no new state has
arrived for ``graph.state_timeout`` it stops commanding and reports ERROR. That policy is
:class:`~dualarm_ros.runtime.ticks.ControllerTicks`; this module is the plumbing.
Refused and counted, besides malformed input: samples stamped over ``graph.state_timeout``
ahead, reference windows wholly past or too far ahead, torques the plant would refuse.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from dualarm_sim.control.controllers import Measurement, controller_params, make_controller
from dualarm_sim.errors import DualarmError
from dualarm_sim.simulation.inputs import DUPLICATE, STALE, InputBuffer
from dualarm_sim.names import controller_state_names, joint_names
from dualarm_sim.model.sensing import object_state_from_joints
from dualarm_sim.ticks import step_ns

from ..runtime.cdr import float64_multiarray_template, joint_state_template, wrench_template
from ..runtime.decode import by_name, decoded, wrench_force
from ..runtime.diagnostics import Counter, Reporter, finite, loop_stats_steps, sent_counts
from ..runtime.idle import IdleWork, log_startup
from ..runtime.lockstep import StartGate, subscribed_by
from ..runtime.loop import DeadlineLoop
from ..runtime.parameters import ScenarioParameters, declare_run
from ..runtime.process import run_node
from ..runtime.rcl import publish_waiting, raw_publish
from ..runtime.sources import SOURCE_TIMEOUT_S, SourceGate, declare_follow
from ..runtime.stamps import NS_PER_S, stamp_to_ns
from ..runtime.ticks import ControllerTicks
from ..runtime.timing import TickTiming
from ..runtime.topics import QOS_STREAM, qos_reference, stream_qos
from .reference_inbox import ReferenceInbox



class ControllerNode(ControllerTicks, Node):
    def __init__(self, intra=None):
        """``intra``: the composed graph's :class:`~dualarm_ros.runtime.intra.IntraProcess`;
        states, wrenches and reference windows then come from the nodes beside it, by call,
        and each is answered at once, with no deadline loop of its own."""
        super().__init__("controller")
        self.intra = intra
        self.params = ScenarioParameters(self, dynamic_sections=("controller", "baseline"),
                                         on_change=self.on_params)
        sc = self.scenario = self.params.scenario
        run = declare_run(self, ("lockstep", "epoch_ns", "observers", "recorder"))
        self.lockstep = run.lockstep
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
        self.epoch_ns = 0 if self.lockstep else run.epoch_ns  # 0: the first state's stamp
        self.epoch_known = self.lockstep or self.epoch_ns != 0
        g = sc.graph  # how far ahead (ticks) an input may be stamped, the most a torque may be
        self.sample_ahead, self.max_tau = -(-step_ns(g.state_timeout) // self.dt_ns), g.max_command_torque

        # States (k, (qs, qds, stamp)) and wrench samples by tick, paired as offline; the
        # state's age here is the real transport's, so no state delay is added.
        self.inputs = InputBuffer(self.k_arms, sc.sim.wrench_delay_steps, 0, keep=64)
        self.k_done = -1
        self.lock = threading.Lock()
        self.rejected = Counter()
        self.status_level = DiagnosticStatus.OK
        self.status_msg = "waiting for state"
        self.stale = False

        # Per tick (reported on /diagnostics and by the benchmark); wall clock: state_arrival
        # is receipt minus the state's stamp, ref_age the tick minus receipt of the newest
        # window, ref_lead how far ahead of the state the reference reaches.
        self.timing = TickTiming(self, ("tick_wall_ns", "compute_ns", "state_age_ns", "state_arrival_ns",
                                        "ref_age_ns", "ref_lead_ns"), self.n_steps, 20000)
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
        self.windows = ReferenceInbox(self, max(2, round(g.reference_horizon / self.dt))
                                      + max(1, round(g.reference_period / self.dt)))
        self.reference = self.windows.reference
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
        self.diagnostics = Reporter(self, self.idle, "dualarm/controller", self.diagnostic_values)
        # Lockstep: the first state is answered once our own writers see every observer.
        obs = run.observers if self.lockstep else 0
        counted = () if obs == 0 else (lambda: self.pub_state.get_subscription_count() >= obs,
                                        lambda: self.pub_cmd.get_subscription_count() >= max(1, obs))
        recorded = () if not (self.lockstep and run.recorder) else tuple(
            lambda pub=pub: subscribed_by(self, pub, run.recorder) for pub in (self.pub_state, self.pub_cmd))
        self.start_gate = StartGate(counted + recorded)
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
        qos_ref, win = qos_reference(sc.graph), self.windows  # windows taken as bytes (reference_inbox.py)
        ref_subs = [self.create_subscription(JointTrajectory, "reference/trajectory",
                                             lambda b: win.defer(b, win.on_trajectory), qos_ref, raw=True),
                    self.create_subscription(JointTrajectory, "reference/internal_force",
                                             lambda b: win.defer(b, win.on_force_ref), qos_ref, raw=True)]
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
        msg = decoded(data, JointState, self.rejected, "joint_states")
        if msg is not None:
            self.on_state(msg)

    def on_state(self, msg: JointState) -> None:
        """Any other JointState layout: names in any order, fully checked."""
        n = len(self.names)
        if len(msg.name) != n or len(msg.position) != n or len(msg.velocity) != n:
            self.rejected.add("wrong array lengths in joint_states")
            return
        cols = by_name(msg.name, (msg.position, msg.velocity), self.name_index, self.rejected, " in joint_states")
        if cols is None:
            return
        pos, vel = cols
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
            if not self.start_gate.open:
                self.try_lockstep()
            return
        if added == STALE:
            self.rejected.add("stale stamp in joint_states")
            return
        self.state_rx_ns = time.time_ns()
        if self.lockstep:
            self.try_lockstep()
            return
        self.timing.state_arrival_ns.append(time.time_ns() - stamp)
        if self.pending is not None and self.inputs.ready(self.pending):
            self.run_tick(time.time_ns())

    def take_intra(self, stamp_w: int, forces, stamp: int, pos, vel) -> None:
        """The plant of this process published its wrench samples and state k (runtime/intra.py):
        stored as the topics' would be, and tick k computed at once (the plant integrates
        period k with the answer)."""
        now = time.time_ns()
        self.timing.tick_wall_ns.append(now)  # the tick opens with the plant's (rate and period error)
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
        msg = decoded(data, WrenchStamped, self.rejected, "wrench")
        force = None if msg is None else wrench_force(msg, self.rejected)
        if force is not None:
            self._store_wrench(i, stamp_to_ns(msg.header.stamp), *force)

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

    # ---------------------------------------------------------------- ticks
    def compute(self, k: int, qs, qds, F_e, stamp_ns: int, now_ns: int) -> bool:
        t = k * self.dt
        ref = self.reference.sample(t)  # at the state's time
        x_d = ref.x
        x, xd = object_state_from_joints(self.model, qs, qds)
        meas = Measurement(t, x, xd, qs, qds, F_e)
        tm = self.timing
        t0 = time.perf_counter_ns()
        taus = self.ctrl.update(t, self.dt, meas, ref)
        tm.compute_ns.append(time.perf_counter_ns() - t0)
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
            tm.state_age_ns.append(now_ns - stamp_ns)
            tm.ref_age_ns.append(now_ns - self.windows.traj_received_ns)
            tm.ref_lead_ns.append(int((self.reference.covered_until - t) * NS_PER_S))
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

    # ----------------------------------------------------------- diagnostics
    def diagnostic_values(self):
        """(level, message, values) of the diagnostics, in steps (:class:`Reporter`)."""
        tm = self.timing
        stats = None
        for stats in loop_stats_steps(tm.tick_wall_ns, self.dt_ns, compute=tm.compute_ns,
                                      state_age=tm.state_age_ns, state_arrival=tm.state_arrival_ns):
            yield
        values = {k: f"{v:.4f}" for k, v in stats.items()}
        values.update({k: str(v) for k, v in self.counts().items()})
        o = getattr(self.ctrl, "out", None)
        if o is not None and self.commands:  # the newest tick's figures (run_all's progress line)
            values["tracking_error_m"] = f"{math.hypot(o.e[0], o.e[1]):.6e}"
            values["internal_force_error_max_N"] = f"{max((abs(v) for v in o.e_FI), default=float('nan')):.6e}"
        values.update(sent_counts([(self.pub_cmd, self.commands), (self.pub_state, self.states_sent)]
                                  + ([(self.pub_arr, self.arr_sent)] if self.pub_arr else [])))
        return self.status_level, self.status_msg, values

    def counts(self) -> dict:
        """The run's counts, as /diagnostics and the timing file name them."""
        return {"ticks": self.ticks, "commands": self.commands, "last_tick": self.k_done,
                "overruns": self.overruns, "missed_ticks": self.loop.missed if self.loop else 0,
                "skipped_no_reference_or_wrench": self.no_reference,
                "stale_wrench": self.inputs.stale_wrench, "state_late": self.state_late,
                "late_states_answered": self.late_answered, "input_rejected": self.rejected.total}

    def stop(self) -> None:
        if self.loop is not None:
            self.loop.stop()
        c = self.counts()
        self.timing.write({"ticks": c["ticks"], "commands_sent": c["commands"], "states_sent": self.states_sent,
                           **{k: c[k] for k in ("missed_ticks", "state_late", "late_states_answered",
                                                "input_rejected")}})


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
