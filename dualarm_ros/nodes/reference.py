"""The reference node: streams x_d(t) and F_Id(t) ahead of time, as timed trajectory windows.

``python -m dualarm_ros.nodes.reference --ros-args -p scenario:=paper``

- ``/reference/trajectory`` (trajectory_msgs/JointTrajectory): joints ``object_x`` and
  ``object_y``; ``header.stamp`` is plant time 0 (the epoch), and each point's
  ``time_from_start`` is its plant time, on the control grid (one knot per control
  period), with positions (m), velocities (m/s) and accelerations (m/s^2). Windows
  follow each other without overlap: every ``graph.reference_period`` one carries the
  knots that came within ``graph.reference_horizon`` of now (reliable, transient local,
  deep enough that a late subscriber still gets every knot ahead of now). This is how ros2_control's JointTrajectoryController
  consumes trajectories: the controller samples the knots at exactly the time it needs.
- ``/reference/internal_force`` (trajectory_msgs/JointTrajectory): joints
  ``arm<i>_fx``, ``arm<i>_fy``; each point's ``effort`` holds the desired internal force
  F_Id (N, world frame), valid from its ``time_from_start`` until the next point.

At start-up the whole trajectory over ``sim.duration`` is checked against the arms'
reachable workspace; an unreachable one is refused with the time, the point and the
arm's reach, and the node exits with code 2.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from dualarm_sim.errors import DualarmError
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.names import internal_force_names
from dualarm_sim.reference.trajectory import Reference
from dualarm_sim.control.safety import validate_trajectory
from dualarm_sim.ticks import step_ns

from ..runtime.cdr import joint_trajectory_cdr
from ..runtime.diagnostics import Counter, Reporter, sent_counts
from ..runtime.idle import IdleWork, log_startup
from ..runtime.loop import DeadlineLoop
from ..runtime.parameters import ScenarioParameters, declare_run, start_epoch_ns
from ..runtime.process import fatal, run_node
from ..runtime.rcl import refresh_sim_time
from ..runtime.topics import qos_reference
from .reference_windows import TRAJECTORY_NAMES


#: How often the reference node checks whether a window is due (wall time).
POLL_NS = 5_000_000


class ReferenceNode(Node):
    def __init__(self, intra=None):
        """``intra``: the composed graph's :class:`~dualarm_ros.runtime.intra.IntraProcess`;
        each window is then also handed to the controller beside it, by call."""
        super().__init__("reference")
        self.intra = intra
        self.params = ScenarioParameters(self)
        sc = self.scenario = self.params.scenario
        run = declare_run(self, ("lockstep", "epoch_ns"))
        self.lockstep = run.lockstep
        self.ref = Reference(sc.reference)
        try:
            validate_trajectory(MultiArmSystem.from_scenario(sc, compiled=sc.graph.compiled_kernels), self.ref,
                                sc.sim.duration)
        except DualarmError as err:
            raise SystemExit(fatal(self, f"trajectory refused: {err}") or 2)
        self.dt = sc.sim.dt
        self.dt_ns = step_ns(self.dt)
        self.epoch_ns = start_epoch_ns(run, sc.graph.start_delay, time.time_ns())
        self.horizon = max(2, int(round(sc.graph.reference_horizon / self.dt)))
        self.every = max(1, int(round(sc.graph.reference_period / self.dt)))
        self.names_f = internal_force_names(sc.k)
        qos = qos_reference(sc.graph)
        self.pub_traj = self.create_publisher(JointTrajectory, "reference/trajectory", qos)
        self.pub_force = self.create_publisher(JointTrajectory, "reference/internal_force", qos)
        # The first knot not sent yet: now, so a reference restarted mid-run (run_all
        # --restart reference) streams on from the present instead of from t = 0.
        self.next_first = max(0, self.now_tick())
        self.windows = 0
        self.publish_window(self.next_first, self.horizon + 1)
        # A wall-time deadline loop polls the node's time (sim or wall), so windows keep ahead
        # of a sim clock that runs faster than real time. (Not an executor timer: in one
        # process with the 1 kHz nodes the executor only runs between their ticks.) On the
        # wall clock it polls half a period after the plant's tick, when the others are idle.
        # Composed (intra): polled by the plant's every tick instead, on plant time, so the
        # windows keep ahead of a plant that catches up after a stall (runtime/intra.py).
        self.loop = None if intra is not None else DeadlineLoop(
            self.epoch_ns if not self.lockstep else time.time_ns(), POLL_NS, self.dt_ns // 2,
            lambda k, now: self.poll(), "reference")
        if intra is not None:
            intra.reference_node = self
        self.rejected, self.idle = Counter(), IdleWork()  # it takes no input: nothing is rejected
        self.diagnostics = Reporter(self, self.idle, "dualarm/reference", self.diagnostic_values)
        log_startup(self, f"reference: {sc.reference.kind}, windows of {self.horizon} knots "
                               f"every {self.every} periods")

    def now_tick(self) -> int:
        if self.intra is not None:  # the plant's tick, in this process
            plant = self.intra.plant
            return plant.k if plant is not None else 0
        if self.lockstep:
            refresh_sim_time(self)  # the lean loop takes /clock only on demand (rcl.clock_subscription)
            return self.get_clock().now().nanoseconds // self.dt_ns
        return (time.time_ns() - self.epoch_ns) // self.dt_ns

    def poll(self) -> None:
        """Send the knots that came within the horizon, once a period's worth is due."""
        end = max(0, self.now_tick()) + self.horizon + 1
        if end - self.next_first >= self.every:
            self.publish_window(self.next_first, end - self.next_first)

    def publish_window(self, first: int, n: int) -> None:
        """Knots first .. first + n - 1 of x_d, and the F_Id profile over the same span.

        Windows follow each other without overlap, so each is small: decoding one costs
        the controller about 7 µs per knot, and a window of 0.5 s (the first design) took
        3-6 ms, i.e. several missed 1 kHz ticks. The bytes are built directly
        (:func:`~dualarm_ros.runtime.cdr.joint_trajectory_cdr`); in the composed graph the
        knots themselves go to the controller beside it.
        """
        dt_ns = self.dt_ns
        knots, pts = [], []
        for j in range(first, first + n):
            x, v, a = self.ref.state(j * self.dt)
            knots.append((x, v, a))
            pts.append((x, v, a, (), j * dt_ns))
        forces, fpts = [], []
        last = None
        for j in range(first, first + n):
            val = self.ref.internal_force(j * self.dt)
            if val != last:
                val = tuple(float(f) for f in val)
                forces.append((j, val))
                fpts.append(((), (), (), val, j * dt_ns))
                last = val
        self.pub_force.publish(joint_trajectory_cdr(self.epoch_ns, "world", self.names_f, fpts))
        self.pub_traj.publish(joint_trajectory_cdr(self.epoch_ns, "world", TRAJECTORY_NAMES, pts))
        if self.intra is not None:
            self.intra.reference(first, knots, forces)
        self.next_first = first + n
        self.windows += 1

    def diagnostic_values(self):
        """(level, message, values) of the diagnostics (:class:`Reporter`; nothing to sort)."""
        values = {"windows": str(self.windows), "next_knot": str(self.next_first),
                  "horizon_s": f"{self.horizon * self.dt:.3f}"}
        values.update(sent_counts([(self.pub_traj, self.windows), (self.pub_force, self.windows)]))
        return DiagnosticStatus.OK, "streaming", values
        yield  # a generator, as Reporter takes it


def main(args=None) -> int:
    return run_node(ReferenceNode, args)


if __name__ == "__main__":
    sys.exit(main())
