"""The viz node: the cell as a 3D scene on ``/viz/markers``, for RViz, Foxglove and bags.

``python -m dualarm_ros.nodes.viz --ros-args -p scenario:=paper [-p rate_hz:=30.0]``

Subscribes to ``/joint_states``, ``/arm<i>/wrench``, ``/reference/trajectory`` and
``/reference/internal_force``; publishes ``/viz/markers`` (visualization_msgs/MarkerArray,
frame ``world``; the markers are listed in :mod:`dualarm_ros.nodes.markers`) at
``rate_hz`` of **plant time** on either clock, each scene with the stamp of the state it
draws. On the sim clock a state is drawn when its stamp reaches the next multiple of
1/rate_hz s, once its wrench samples and reference are in (a state whose inputs never
came, at a start where the node matched late, is left out); on the wall clock, where plant
time is real time, the newest state is taken every 1/rate_hz s. The geometry is the
scenario's (:mod:`dualarm_sim.drawing.scene`): the arms by forward kinematics of the joint states,
the object where the joints put it.

Not the plant: the 1 kHz loop publishes no markers. On the sim clock run_all runs this node
inside the composed graph's process (messages between its nodes stay in-process); on the
wall clock as a process of its own.
"""

from __future__ import annotations

import bisect
import sys
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from dualarm_sim.errors import ParameterError
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.names import internal_force_names, joint_names
from dualarm_sim.drawing.scene import object_box, scene_at
from dualarm_sim.ticks import step_ns, tick_of

from ..runtime.cdr import joint_state_template, wrench_template
from ..runtime.diagnostics import finite
from ..runtime.idle import log_startup
from ..runtime.parameters import ScenarioParameters
from ..runtime.loop import DeadlineLoop
from ..runtime.process import run_node
from ..runtime.rcl import taker
from ..runtime.stamps import NS_PER_S
from ..runtime.topics import QOS_STREAM, qos_reference
from .markers import SceneSerializer
from .reference_windows import WindowRefused, internal_force_window_bytes, trajectory_positions_bytes

#: The drawn reference path: x_d from this long ago ... (s)
PATH_BEHIND_S = 6.3
#: ... to the end of the newest window, one point every this many ticks.
PATH_EVERY_TICKS = 20
#: Wall clock: the most windows of each topic one scene takes (a scene's 33 ms hold about
#: 2 of each; a flood cannot hold the loop).
WINDOWS_PER_POLL = 16
#: Wall clock: how often the loop serves the viz node's parameter services (ns).
EXECUTOR_EVERY_NS = 500_000_000


class VizNode(Node):
    def __init__(self):
        super().__init__("viz")
        self.params = ScenarioParameters(self)
        sc = self.params.scenario
        self.declare_parameter("rate_hz", 30.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE, read_only=True,
            description="markers per second of plant time (Hz, > 0 and at most 1/sim.dt)"))
        rate = float(self.get_parameter("rate_hz").value)
        self.dt_ns = step_ns(sc.sim.dt)
        if not (rate > 0.0 and rate <= NS_PER_S / self.dt_ns):
            raise ParameterError(f"rate_hz = {rate!r} Hz is out of range: allowed (0, {NS_PER_S / self.dt_ns:g}] Hz "
                                 "(at most one scene per control period)")
        self.every_ns = max(self.dt_ns, int(round(NS_PER_S / rate / self.dt_ns)) * self.dt_ns)
        self.model = MultiArmSystem.from_scenario(sc, compiled=False)
        self.k = sc.k
        self.box = object_box(sc)
        self.serializer = SceneSerializer(self.box)
        self.names = joint_names(self.k)
        self.js_tpl = joint_state_template(self.names)
        self.w_tpl = wrench_template("world")
        self.forces = np.full(2 * self.k, np.nan)
        self.force_stamps = np.full(self.k, -1, dtype=np.int64)
        self.pending = None   # (stamp, positions) due to be drawn once its wrench samples are in
        self.epoch_ns = None  # plant time 0 on the ROS clock: the reference's windows carry it
        self.reference = DrawnReference(int(PATH_BEHIND_S * NS_PER_S / self.dt_ns), PATH_EVERY_TICKS)
        self.F_Id = deque()   # (tick, values), in time order
        self.next_ns = None
        self.drawn = 0
        self.incomplete = 0  # sim clock: states not drawn, their inputs missing
        self.rejected = 0
        # On the sim clock every state is drawn as it comes (in the composed process, stamps
        # exactly every_ns apart). On the wall clock nothing is taken between scenes:
        # 1-deep best-effort readers keep the newest sample of the plant's throttled streams
        # (/joint_states_throttle, /arm<i>/wrench_throttle at graph.throttle_rate: a reader of
        # the 1 kHz streams cost this process and the loop every delivery; remap them to the
        # 1 kHz topics for a plant that has none), the reference windows wait in their readers'
        # history (keep last horizon / period + 2: 12 windows, 0.24 s, by default), and a
        # deadline every_ns apart takes them all and draws. The process then wakes 30 times
        # a second, not at every message or millisecond (docs/performance.md, the viz node).
        self.polled = not self.get_parameter("use_sim_time").value
        qos = qos_reference(sc.graph)
        self.force_names = internal_force_names(self.k)
        if self.polled:
            newest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            subs = [self.create_subscription(JointState, "joint_states_throttle", _unused, newest, raw=True)]
            subs += [self.create_subscription(WrenchStamped, f"arm{i + 1}/wrench_throttle", _unused, newest,
                                              raw=True) for i in range(self.k)]
            windows = [self.create_subscription(JointTrajectory, "reference/trajectory", _unused, qos, raw=True),
                       self.create_subscription(JointTrajectory, "reference/internal_force", _unused, qos, raw=True)]
            self.polled_subscriptions = subs + windows  # taken by poll(), never by the loop (runtime/loop.py)
            self._takes = [taker(sub.handle) for sub in subs]
            self._window_takes = [(taker(windows[0].handle), self.on_trajectory),
                                  (taker(windows[1].handle), self.on_force_ref)]
            # Nothing here needs the loop's sub-millisecond precision: the loop sleeps to the
            # deadline itself (no early wake-up and spin) and serves parameters every 0.5 s.
            self.loop = DeadlineLoop(time.time_ns(), self.every_ns, 0, lambda k, now: self.poll(), "viz",
                                     spin_ns=0)
            self.max_wait_ns = self.every_ns
            self.executor_every_ns = EXECUTOR_EVERY_NS
        else:
            self.create_subscription(JointState, "joint_states", self.on_state_raw, QOS_STREAM, raw=True)
            for i in range(self.k):
                self.create_subscription(WrenchStamped, f"arm{i + 1}/wrench",
                                         lambda data, i=i: self.on_wrench_raw(i, data), QOS_STREAM, raw=True)
            self.create_subscription(JointTrajectory, "reference/trajectory", self.on_trajectory, qos, raw=True)
            self.create_subscription(JointTrajectory, "reference/internal_force", self.on_force_ref, qos, raw=True)
        self.pub = self.create_publisher(MarkerArray, "viz/markers", 10)
        log_startup(self, f"viz: {self.k} arms, /viz/markers every {self.every_ns / 1e6:g} ms of plant time")

    # ------------------------------------------------------------------ inputs
    def on_wrench_raw(self, i: int, data: bytes) -> None:
        if not self.w_tpl.matches(data):
            self.rejected += 1
            return
        v = self.w_tpl.unpack(data)
        if finite((v["fx"], v["fy"])) and v["stamp"] >= self.force_stamps[i]:
            self.forces[2 * i:2 * i + 2] = v["fx"], v["fy"]
            self.force_stamps[i] = v["stamp"]

    def on_trajectory(self, data: bytes) -> None:
        try:
            epoch, first, xs = trajectory_positions_bytes(data, self.dt_ns)
        except WindowRefused:
            self.rejected += 1
            return
        self.epoch_ns = epoch
        self.reference.add(first, xs)

    def on_force_ref(self, data: bytes) -> None:
        try:
            _epoch, entries = internal_force_window_bytes(data, self.force_names, self.dt_ns)
        except WindowRefused:
            self.rejected += 1
            return
        for tick, values in entries:
            while self.F_Id and self.F_Id[-1][0] >= tick:  # a newer window replaces what it covers
                self.F_Id.pop()
            self.F_Id.append((tick, values))

    def poll(self) -> None:
        """Wall clock: take the reference windows that came, then draw the newest state with
        the newest wrench samples (all taken here)."""
        for take, handle in self._window_takes:
            for _ in range(WINDOWS_PER_POLL):
                got = take(JointTrajectory, True)
                if got is None:
                    break
                handle(got[0])
        for i, take in enumerate(self._takes[1:]):
            got = take(WrenchStamped, True)
            if got is not None:
                self.on_wrench_raw(i, got[0])
        got = self._takes[0](JointState, True)
        state = None if got is None else self._state(got[0])
        if state is not None and (self.next_ns is None or state[0] > self.next_ns - self.every_ns):
            self.next_ns = state[0] + self.every_ns
            self.draw(*state)

    def _state(self, data: bytes):
        """``(stamp, positions)`` of a /joint_states message in the plant's layout, else None (counted)."""
        if not self.js_tpl.matches(data):
            self.rejected += 1
            return None
        v = self.js_tpl.unpack(data)
        if not finite(v["position"]):
            self.rejected += 1
            return None
        return v["stamp"], v["position"]

    def on_state_raw(self, data: bytes) -> None:
        if not self.js_tpl.matches(data):
            self.rejected += 1
            return
        v = self.js_tpl.unpack(data)
        stamp = v["stamp"]
        if self.next_ns is not None and stamp < self.next_ns:
            return
        pos = v["position"]
        if not finite(pos):
            self.rejected += 1
            return
        self.next_ns = (stamp // self.every_ns + 1) * self.every_ns
        if self.pending is not None:  # its wrench samples or reference never came (a reader
            self.incomplete += 1      # that matched after they were sent): not drawn, counted
        self.pending = (stamp, pos)
        self.after_drain()

    def after_drain(self) -> None:
        """Draw the pending state once every arm's wrench sample of its stamp and the
        reference at its time are in (the loop calls this after each pass over the
        subscriptions); if they never come before the next state due, it is not drawn."""
        if self.pending is None or self.force_stamps.min() < self.pending[0] or self.epoch_ns is None:
            return
        tick = tick_of(self.pending[0], self.epoch_ns, self.dt_ns)
        if tick in self.reference.x_d and self.F_Id and self.F_Id[0][0] <= tick:
            self.draw(*self.pending)
            self.pending = None

    # ------------------------------------------------------------------ output
    def _reference_at(self, tick: int):
        """x_d at ``tick``, the drawn path around it, and F_Id in force at ``tick``."""
        x_d, path = self.reference.at(tick)
        while len(self.F_Id) > 1 and self.F_Id[1][0] <= tick:
            self.F_Id.popleft()
        F_Id = self.F_Id[0][1] if self.F_Id and self.F_Id[0][0] <= tick else None
        return x_d, path, F_Id

    def draw(self, stamp_ns: int, pos) -> None:
        qs = [(pos[2 * i], pos[2 * i + 1]) for i in range(self.k)]
        x_d, path, F_Id = (None, None, None)
        if self.epoch_ns is not None:
            x_d, path, F_Id = self._reference_at(tick_of(stamp_ns, self.epoch_ns, self.dt_ns))
        forces = None if np.isnan(self.forces).any() else self.forces
        t = (stamp_ns - (self.epoch_ns or 0)) / NS_PER_S
        scene = scene_at(self.model, qs, t=t, forces=forces, F_Id=F_Id, x_d=x_d)
        self.pub.publish(self.serializer.serialize(scene, stamp_ns, path))  # = scene_markers(...)
        self.drawn += 1


class DrawnReference:
    """x_d of the reference windows received, by tick, and the drawn path through it.

    The path is x_d every ``every_ticks`` ticks from ``behind_ticks`` before the scene's tick
    to the end of the newest window. Windows come in time order, each with the knots after
    the last, so the path is kept as it grows: a window appends its points, a scene drops
    those that fell behind (recomputing it from every knot each scene took about 2 ms). A
    window that restates ticks already held rebuilds it from the knots.
    """

    def __init__(self, behind_ticks: int, every_ticks: int):
        self.behind, self.every = behind_ticks, every_ticks
        self.x_d = {}           # tick -> (x, y), every knot received and not dropped
        self._low = None        # no tick below this one is in x_d
        self._ticks = []        # the path's ticks (multiples of every_ticks in x_d), sorted
        self._xy = np.empty((0, 2))
        self._n = 0             # rows of _xy in use: the path's points, in _ticks' order
        self._stale = False     # the path must be rebuilt from x_d

    def add(self, first: int | None, xs: list) -> None:
        """The knots ``first``, ``first + 1``, ... of a window, x_d of each."""
        if not xs:
            return
        x_d = self.x_d
        x_d.update(zip(range(first, first + len(xs)), xs))
        if self._low is None or first < self._low:
            self._low = first
        start = -(-first // self.every) * self.every
        ticks = range(start, first + len(xs), self.every)
        if not ticks or self._stale:
            return
        if self._ticks and ticks[0] <= self._ticks[-1]:
            self._stale = True  # restated ticks: rebuilt at the next scene
            return
        n = self._n + len(ticks)
        if n > len(self._xy):
            grown = np.empty((max(64, 2 * n), 2))
            grown[:self._n] = self._xy[:self._n]
            self._xy = grown
        self._xy[self._n:n] = [x_d[t] for t in ticks]
        self._n = n
        self._ticks.extend(ticks)

    def at(self, tick: int):
        """``(x_d at tick or None, the path as an (n, 2) array or None)``, dropping every
        knot more than ``behind_ticks`` before ``tick``."""
        x = self.x_d.get(tick)
        cutoff = tick - self.behind
        if self._low is not None and self._low < cutoff:
            if cutoff - self._low > 2 * len(self.x_d):  # a long gap: filter what is there
                self.x_d = {t: v for t, v in self.x_d.items() if t >= cutoff}
            else:
                for t in range(self._low, cutoff):
                    self.x_d.pop(t, None)
            self._low = cutoff
        if self._stale:
            self._ticks = sorted(t for t in self.x_d if t % self.every == 0)
            self._xy = np.array([self.x_d[t] for t in self._ticks], dtype=float).reshape(-1, 2)
            self._n = len(self._ticks)
            self._stale = False
        drop = bisect.bisect_left(self._ticks, cutoff)
        if drop:
            del self._ticks[:drop]
            self._xy[:self._n - drop] = self._xy[drop:self._n]
            self._n -= drop
        return x, (self._xy[:self._n] if self._n > 1 else None)


def _unused(_data) -> None:
    """The callback of a polled subscription: never called (runtime/loop.py)."""


def main(args=None) -> int:
    return run_node(VizNode, args)


if __name__ == "__main__":
    sys.exit(main())
