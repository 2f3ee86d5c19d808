"""The plant node: integrates the cell (dualarm_sim's plant) and publishes what sensors see.

``python -m dualarm_ros.nodes.plant --ros-args -p scenario:=paper [-p lockstep:=true] [-p plant.engine:=mujoco]``

The engine is the one ``plant.engine`` names (:func:`dualarm_sim.model.engines.make_plant`): our
closed-chain model or MuJoCo, behind one interface, with the same topics either way.

Publishes (topic names are defaults; remap with ``-r``):

- ``/joint_states`` (sensor_msgs/JointState): ``arm<i>_joint<j>`` position, velocity and
  effort; ``header.stamp`` is the state's time; effort is the torque applied over the
  period that ended at that time.
- ``/arm<i>/wrench`` (geometry_msgs/WrenchStamped, frame ``world``): the force end effector
  i applies to the object, sampled at the start of each period right after that period's
  command took effect (stamp = that time). Torque is zero (point contact).
- ``/object/state`` (nav_msgs/Odometry, frame ``world``, child ``object``): object position
  and velocity.
- ``/clock`` (rosgraph_msgs/Clock) with ``lockstep:=true``.
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) once per second.

Subscribes to ``/joint_commands`` (sensor_msgs/JointState, effort field, stamp = the state
it answers), or with ``command_interface:=multiarray`` to ``/effort_controller/commands``
(std_msgs/Float64MultiArray, in ``/joint_states`` order, unstamped). The latest valid command is held (zero-order hold). Without a
valid command for ``graph.watchdog_timeout`` of plant time the plant applies the safe hold
(gravity compensation plus damping), reports it, and resumes when commands return: the
library's :class:`dualarm_sim.control.safety.SafeHoldSupervisor` picks each period's torque, and
this node logs its events as idle work.

Clocks: wall (default) steps at ``epoch_ns + k dt`` of real time, integrating the period
that just ended with the command that arrived during it; ``lockstep:=true`` publishes
``/clock`` and advances one period only when the command for the current state arrives,
so a run is deterministic and as fast as the CPU allows.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_sim.model.engines import make_plant
from dualarm_sim.errors import DualarmError
from dualarm_sim.analysis.metrics import percentile
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.names import joint_names
from dualarm_sim.control.safety import SafeHoldSupervisor
from dualarm_sim.ticks import step_ns, tick_of

from ..runtime.cdr import clock_template, joint_state_template, odometry_template, wrench_template
from ..runtime.decode import by_name, decoded
from ..runtime.diagnostics import Counter, Reporter, finite, recent, sent_counts
from ..runtime.idle import IdleWork, log_later, log_startup
from ..runtime.lockstep import StartGate, subscribed_by
from ..runtime.loop import DeadlineLoop
from ..runtime.parameters import ScenarioParameters, declare_run, start_epoch_ns
from ..runtime.process import fatal, run_node
from ..runtime.rcl import publish_waiting, raw_publish
from ..runtime.sources import SOURCE_TIMEOUT_S, SourceGate, declare_follow
from ..runtime.stamps import NS_PER_S, stamp_to_ns
from ..runtime.ticks import PlantTicks
from ..runtime.timing import TickTiming
from ..runtime.topics import QOS_CLOCK, QOS_STREAM, stream_qos



class PlantNode(PlantTicks, Node):
    def __init__(self, intra=None):
        """``intra``: the composed graph's :class:`~dualarm_ros.runtime.intra.IntraProcess`;
        commands then come from the controller beside it, by call, not from the topic."""
        super().__init__("plant")
        self.intra = intra
        self.params = ScenarioParameters(self)
        sc = self.scenario = self.params.scenario
        run = declare_run(self, ("lockstep", "epoch_ns", "observers", "recorder"))
        self.lockstep = run.lockstep
        self.system = MultiArmSystem.from_scenario(sc, compiled=sc.graph.compiled_kernels)
        self.k_arms = self.system.k
        self.names = joint_names(self.k_arms)
        self.name_index = {n: i for i, n in enumerate(self.names)}
        self.dt = sc.sim.dt
        self.dt_ns = step_ns(self.dt)
        self.substeps = sc.sim.substeps
        self.max_tau = sc.graph.max_command_torque
        self.n_steps = int(round(sc.sim.duration / self.dt))
        self.epoch_ns = start_epoch_ns(run, sc.graph.start_delay, time.time_ns())

        # The physics: the engine plant.engine names, at the initial state (its wrench: tick -1's).
        try:
            self.plant = make_plant(sc, self.system)
        except DualarmError as err:  # out of reach, MuJoCo missing, a user's MJCF refused
            raise SystemExit(fatal(self, f"cannot start: {err}") or 2)
        self.system.warm_up(tuple(sc.initial.x))  # kernels loaded now, not in the first ticks
        self.measure()
        self.k = 0
        self.F_sample = self.plant.F_e
        self.tau_applied = [(0.0, 0.0)] * self.k_arms
        self.cmd = None          # (k the command answers, taus)
        self.finished = False
        self.last_cmd_k = -1     # the newest tick a command was accepted for (the bench's loss count)

        # Bookkeeping, reported on /diagnostics.
        self.rejected = Counter()
        self.accepted = 0
        self.published_wall = deque(maxlen=4096)  # (k, wall ns when state k was published)
        self.tick_started_ns = 0  # wall ns when the newest wall-clock tick began
        # Per tick; wall clock: tick_late is the tick's start minus its deadline, publish_done
        # the last publish done minus the deadline.
        tm = self.timing = TickTiming(self, ("latency_ns", "tick_late_ns", "publish_done_ns", "step_cost_ns"),
                                      self.n_steps, 5000)
        self.latency_ns, self.step_cost_ns = tm.latency_ns, tm.step_cost_ns  # the hot path's
        self.tick_late_ns, self.publish_done_ns = tm.tick_late_ns, tm.publish_done_ns
        # The watchdog: held command or safe hold, late commands and holds counted (with
        # the ticks they ran in, the whole run for the timing file).
        self.watchdog = SafeHoldSupervisor.from_scenario(self.system, sc, keep=tm.n_keep)
        self.sent = 0                                # states (and wrench, odometry) published
        self.clock_sent = 0
        self.last_cmd_wall = None
        # Wall times (ns) of the lockstep phases, for the bench's start-up and run figures
        # (dualarm_ros.perf.lockstep): state 0 first offered, first command, last step.
        self.offered_wall_ns = 0
        self.first_cmd_wall_ns = 0
        self.finished_wall_ns = 0

        # Pre-serialized messages (cdr.py): the hot path writes numbers into fixed bytes.
        self.js_tpl = joint_state_template(self.names)
        self.odom_tpl = odometry_template("world", "object")
        self.w_tpl = wrench_template("world")
        self.cmd_tpl = joint_state_template(self.names, ("effort",))
        self.clock_tpl = clock_template()

        qos = stream_qos(self.lockstep)  # keep all on the sim clock: no observer loses a step
        self.pub_js = self.create_publisher(JointState, "joint_states", qos)
        self.pub_w = [self.create_publisher(WrenchStamped, f"arm{i + 1}/wrench", qos)
                      for i in range(self.k_arms)]
        self.pub_odom = self.create_publisher(Odometry, "object/state", qos)
        self.pub_clock = self.create_publisher(Clock, "/clock", QOS_CLOCK) if self.lockstep else None
        if self.lockstep:  # a full keep-all queue makes publish wait, not fail
            for pub in (self.pub_js, *self.pub_w, self.pub_odom, self.pub_clock):
                publish_waiting(pub, self.context)
        # The hot path: one precompiled struct per message, rclpy's raw publish (cdr.py, rcl.py).
        self.pack_w, self.pack_js = self.w_tpl.packer("fx", "fy"), self.js_tpl.packer("position", "velocity", "effort")
        self.pack_odom = self.odom_tpl.packer("x", "y", "vx", "vy")
        self.send_w = [raw_publish(pub) for pub in self.pub_w]
        self.send_js, self.send_odom = raw_publish(self.pub_js), raw_publish(self.pub_odom)
        # Wall clock: every throttle_every-th state and wrench sample again, at the rate an
        # observer draws (the viz node), so it need not read 1,000 messages a second per topic.
        rate = 0.0 if self.lockstep else sc.graph.throttle_rate
        self.throttle_every = max(1, int(round(1.0 / (rate * self.dt)))) if rate > 0.0 else 0
        if self.throttle_every:
            self.send_w_throttle = [raw_publish(self.create_publisher(WrenchStamped, f"arm{i + 1}/wrench_throttle",
                                                                      qos)) for i in range(self.k_arms)]
            self.send_js_throttle = raw_publish(self.create_publisher(JointState, "joint_states_throttle", qos))
        self.declare_parameter("command_interface", "joint_state", ParameterDescriptor(
            description="which command stream drives the plant: joint_state (stamped "
                        "sensor_msgs/JointState on joint_commands) or multiarray (ros2_control's "
                        "std_msgs/Float64MultiArray on effort_controller/commands, unstamped: "
                        "taken as answering the newest state)", read_only=True,
            additional_constraints="one of 'joint_state', 'multiarray'"))
        self.command_interface = self.get_parameter("command_interface").value
        if self.command_interface not in ("joint_state", "multiarray"):
            raise SystemExit(fatal(self, f"command_interface = {self.command_interface!r} is not allowed: "
                                         "one of 'joint_state', 'multiarray'") or 2)
        self.source_gates = {}
        if intra is not None:
            intra.plant = self  # commands by call (runtime/intra.py): no subscription
        elif self.command_interface == "joint_state":
            sub = self.create_subscription(JointState, "joint_commands", self.on_command_raw, QOS_STREAM, raw=True)
        else:
            sub = self.create_subscription(Float64MultiArray, "effort_controller/commands", self.on_multiarray,
                                           QOS_STREAM)
        if intra is None:  # one controller at a time (sources.py)
            self.source_gates = {sub: SourceGate(self, "controller", "commands", [sub.topic_name], self.rejected,
                                                 SOURCE_TIMEOUT_S, declare_follow(self, "controller"))}
        self.idle = IdleWork()
        self.diagnostics = Reporter(self, self.idle, "dualarm/plant", self.diagnostic_values)

        self.lock = threading.Lock()
        if self.lockstep:
            self.started = False
            # Lockstep start: state 0 is offered once our own writers see every observer.
            obs, topic = run.observers, ("joint_commands" if self.command_interface == "joint_state"
                                         else "effort_controller/commands")
            recorded = [lambda pub=pub: subscribed_by(self, pub, run.recorder)
                        for pub in (self.pub_js, self.pub_odom, *self.pub_w, self.pub_clock)]
            self.start_gate = StartGate((lambda: self.pub_js.get_subscription_count() >= max(1, obs),
                                         lambda: self.pub_odom.get_subscription_count() >= obs,
                                         lambda: self.count_subscribers("controller/state") >= obs,
                                         lambda: self.count_publishers(topic) > 0, *recorded), latch=False)
            self.waiting_since = time.monotonic()
            self.free_running = False
            # A wall-time deadline loop, not an executor timer: the executor serves one callback
            # per pass, and this one must not crowd out the diagnostics.
            self.loop = DeadlineLoop(time.time_ns(), 10_000_000, 0, lambda k, now: self.lockstep_watch(),
                                     "lockstep watch")
            self.publish_clock(0)
        else:
            self.catch_up_wait_ns = int(round(sc.graph.catch_up_wait * NS_PER_S))
            # Composed (intra): the command answering each state is in before the tick ends,
            # and no other process waits on this loop's timing, so it sleeps, never spins.
            self.loop = DeadlineLoop(self.epoch_ns, self.dt_ns, 0, self.wall_tick, "plant",
                                     catch_up=True, first_tick=0, not_before=self.catch_up_hold,
                                     spin_ns=0 if intra is not None else None)
        p = sc.plant
        engine = (f"{self.substeps} RK4 substeps" if self.plant.engine == "analytic"
                  else f"MuJoCo {p.integrator} at {p.timestep * 1e3:g} ms")
        log_startup(self,
            f"plant: {self.k_arms} arms, dt {self.dt * 1e3:g} ms, {engine}, "
            f"{'lockstep sim clock' if self.lockstep else f'wall clock, epoch {self.epoch_ns}'}")

    # ------------------------------------------------------------- commands
    def _accept(self, stamp_ns: int | None, taus) -> None:
        """Validate a decoded command; hold it if valid, count it if not."""
        k_cmd = self.k if stamp_ns is None else None
        if stamp_ns is not None:
            k_cmd = tick_of(stamp_ns, self.epoch_ns, self.dt_ns)
            if k_cmd > self.k:
                self.rejected.add("stamp in the future")
                return
            if k_cmd < self.k - self.watchdog.timeout_steps:
                self.rejected.add("stale stamp")
                return
            if self.cmd is not None and k_cmd < self.cmd[0]:
                self.rejected.add("older than the held command")
                return
        with self.lock:
            self.cmd = (k_cmd, taus)
        self.accepted += 1
        self.last_cmd_k = max(self.last_cmd_k, k_cmd)
        now = time.time_ns()
        self.last_cmd_wall = now
        if not self.first_cmd_wall_ns:
            self.first_cmd_wall_ns = now
            self.diagnostics.soon()  # the run has begun: run_all counts a child's death from here as mid-run
        for k_pub, wall in reversed(self.published_wall):  # one thread: no copy needed
            if k_pub == k_cmd:
                self.latency_ns.append(now - wall)
                break
            if k_pub < k_cmd:
                break
        if self.lockstep and k_cmd == self.k and not self.finished:
            self.waiting_since = time.monotonic()  # the last step a command caused
            self.step_and_publish()

    def _decode_efforts(self, names, efforts):
        n = len(self.names)
        if len(efforts) != len(names):
            self.rejected.add("effort length differs from name length")
            return None
        if len(names) != n:
            self.rejected.add(f"wrong number of joints (expected {n})")
            return None
        cols = by_name(names, (efforts,), self.name_index, self.rejected)
        return None if cols is None else self._check_values(cols[0])

    def _check_values(self, vals):
        if not finite(vals):
            self.rejected.add("NaN or Inf effort")
            return None
        for v in vals:
            if abs(v) > self.max_tau:
                self.rejected.add("effort out of range")
                return None
        return [(vals[2 * i], vals[2 * i + 1]) for i in range(self.k_arms)]

    def on_command_raw(self, data: bytes) -> None:
        """Commands, serialized: the controller's own layout is read in place (cdr.py)."""
        if self.cmd_tpl.matches(data):
            v = self.cmd_tpl.unpack(data)
            taus = self._check_values(v["effort"])
            if taus is not None:
                self._accept(v["stamp"], taus)
            return
        msg = decoded(data, JointState, self.rejected, "joint_commands")
        if msg is not None:
            self.on_command(msg)

    def on_command(self, msg: JointState) -> None:
        taus = self._decode_efforts(msg.name, msg.effort)
        if taus is not None:
            self._accept(stamp_to_ns(msg.header.stamp), taus)

    def take_intra(self, stamp_ns: int, taus) -> None:
        """A command from the controller of this process (runtime/intra.py): checked by it
        already (finite, within graph.max_command_torque), so only its stamp is."""
        self._accept(stamp_ns, taus)

    def on_multiarray(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != len(self.names):
            self.rejected.add(f"wrong number of joints (expected {len(self.names)})")
            return
        taus = self._check_values(list(msg.data))
        if taus is not None:
            self._accept(None, taus)

    # -------------------------------------------------------------- physics
    def select_torque(self):
        """The held command, or the safe hold when the watchdog has expired; its events are
        logged as idle work."""
        with self.lock:
            cmd = self.cmd
        wd = self.watchdog
        tau = wd.select(self.k, cmd, self.x, self.xd)
        if wd.state.event is not None:
            log_later(self, "warn", wd.message())
        return tau

    @property
    def holding(self) -> bool:
        """In the safe hold (the watchdog expired, no command back yet)."""
        return self.watchdog.state.holding

    def hold_moved_m(self) -> float:
        """How far the object is from where the last safe hold began (m)."""
        return self.watchdog.moved_m(self.x)

    def measure(self) -> None:
        """The plant's measurement now: the object's state, and the joint states to publish."""
        m = self.meas = self.plant.measure()
        self.x, self.xd = tuple(m.x), tuple(m.xd)

    def step(self) -> None:
        """Integrate [t_k, t_k+1] with the selected torque; the wrench sample of tick k comes free."""
        tau = self.select_torque()
        t0 = time.perf_counter_ns()
        try:
            F_e = self.plant.step(tau, self.dt)
            self.measure()  # out of reach: the WorkspaceError, at the time it belongs to
        except DualarmError as err:
            fatal(self, f"plant stopped at t = {self.k * self.dt:.4f} s: {err}", code=3)
            raise
        if not finite((*self.x, *self.xd)):
            fatal(self, f"plant stopped at t = {self.k * self.dt:.4f} s: non-finite state {self.x}, {self.xd}",
                  code=3)
            raise DualarmError("non-finite state")
        self.step_cost_ns.append(time.perf_counter_ns() - t0)
        self.F_sample = F_e
        self.tau_applied = tau
        self.k += 1

    def publish(self, wrench_k: int) -> None:
        """Publish the wrench sample of tick ``wrench_k`` and the state of tick ``self.k``.

        The wrenches go first and the joint states right after: the controller computes
        when the state arrives, and the wrench sample it pairs with is then already in.
        """
        qs, qds = self.meas.q, self.meas.qd
        ns = self.epoch_ns + self.k * self.dt_ns
        ns_w = self.epoch_ns + wrench_k * self.dt_ns
        throttle = self.throttle_every and self.k % self.throttle_every == 0
        for i, (send, (fx, fy)) in enumerate(zip(self.send_w, self.F_sample)):
            w = self.pack_w(ns_w, fx, fy)
            send(w)
            if throttle:
                self.send_w_throttle[i](w)
        self.published_wall.append((self.k, time.time_ns()))
        pos, vel = [v for q in qs for v in q], [v for q in qds for v in q]
        js = self.pack_js(ns, pos, vel, [v for t in self.tau_applied for v in t])
        self.send_js(js)
        odom = self.pack_odom(ns, self.x[0], self.x[1], self.xd[0], self.xd[1])
        self.send_odom(odom)
        self.sent += 1
        if throttle:
            self.send_js_throttle(js)
        if self.intra is not None:
            self.intra.collect("object", odom)
            self.intra.state(ns_w, self.F_sample, ns, pos, vel)  # the controller answers now
        if not self.lockstep:
            self.publish_done_ns.append(time.time_ns() - ns)

    def publish_clock(self, k: int) -> None:
        self.pub_clock.publish(self.clock_tpl.pack({"clock": self.epoch_ns + k * self.dt_ns}, {}))
        self.clock_sent += 1

    # ----------------------------------------------------------- diagnostics
    def diagnostic_values(self):
        """(level, message, values) of the diagnostics, in steps (:class:`Reporter`)."""
        lat = sorted(recent(self.latency_ns))
        yield
        cost = sorted(recent(self.step_cost_ns))
        yield
        late = sorted(recent(self.tick_late_ns))
        yield
        done = sorted(recent(self.publish_done_ns))
        yield

        def pct(v, p):
            return percentile(v, p) / 1e6

        wd = self.watchdog.state
        level, message = ((DiagnosticStatus.WARN, "safe hold: no valid command (watchdog)") if wd.holding
                          else (DiagnosticStatus.OK, "finished" if self.finished else "running"))
        lag_ms = (time.time_ns() - (self.epoch_ns + self.k * self.dt_ns)) / 1e6 if not self.lockstep else 0.0
        values = {
            "sim_time_s": f"{self.k * self.dt:.6f}", "steps": str(self.k), "engine": self.plant.engine,
            # soft grasps (MuJoCo): the largest distance between an end effector and its grasp point
            "constraint_violation_max_m": f"{self.plant.max_violation:.3g}",
            "object_x_m": f"{self.x[0]:.6f}", "object_y_m": f"{self.x[1]:.6f}",
            "mode": "hold" if wd.holding else "command",
            "watchdog_engagements": str(wd.engagements), "hold_steps": str(wd.hold_steps),
            "hold_moved_mm": f"{self.hold_moved_m() * 1e3:.3f}",
            "hold_started_s": "" if wd.hold_started_s is None else f"{wd.hold_started_s:.3f}",
            # plant time from the end of the last commanded period to the hold
            "hold_after_last_command_ms": "" if wd.last_command_s is None or wd.hold_started_s is None
            else f"{(wd.hold_started_s - wd.last_command_s - self.dt) * 1e3:.1f}",
            "commands_accepted": str(self.accepted), "commands_rejected": str(self.rejected.total),
            "commands_late": str(wd.late),
            "latency_ms_p50": f"{pct(lat, 0.5):.4f}", "latency_ms_p99": f"{pct(lat, 0.99):.4f}",
            "latency_ms_max": f"{(lat[-1] / 1e6) if lat else float('nan'):.4f}",
            "step_cost_ms_p50": f"{pct(cost, 0.5):.4f}", "step_cost_ms_p99": f"{pct(cost, 0.99):.4f}",
            "wall_minus_plant_time_ms": f"{lag_ms:.3f}",
            "tick_late_ms_p50": f"{pct(late, 0.5):.4f}", "tick_late_ms_p99": f"{pct(late, 0.99):.4f}",
            "tick_late_ms_max": f"{(late[-1] / 1e6) if late else float('nan'):.4f}",
            "published_ms_p50": f"{pct(done, 0.5):.4f}", "published_ms_p99": f"{pct(done, 0.99):.4f}",
        }
        values.update(sent_counts([(p, self.sent) for p in (self.pub_js, self.pub_odom, *self.pub_w)]
                                  + ([(self.pub_clock, self.clock_sent)] if self.pub_clock else [])))
        return level, message, values

    def stop(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.stop()
        wd = self.watchdog.state
        self.timing.write({
            "sent": self.sent, "commands_accepted": self.accepted, "last_command_tick": self.last_cmd_k,
            "commands_rejected": self.rejected.total, "commands_late": wd.late,
            "late_command_ticks": wd.late_ticks, "hold_ticks": wd.hold_ticks,
            "watchdog_engagements": wd.engagements, "hold_steps": wd.hold_steps,
            "clock_sent": self.clock_sent, "steps": self.k, "offered_wall_ns": self.offered_wall_ns,
            "first_command_wall_ns": self.first_cmd_wall_ns, "finished_wall_ns": self.finished_wall_ns,
            **self.rejected.arrays()})


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
