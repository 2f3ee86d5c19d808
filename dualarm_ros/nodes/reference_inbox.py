"""The controller node's reference inputs: windows of x_d(t) and F_Id, checked and merged.

Windows come 0.2 s ahead, taken as bytes and decoded as idle work (a window's decode costs
~0.3 ms, which at the wrong moment delayed a tick), then checked
(:mod:`.reference_windows`) and merged into :class:`dualarm_sim.simulation.inputs.StreamedReference`.
A window wholly past, or reaching further ahead than the reference ever sends, is refused
and counted: merged, it would replace the knots held for the ticks to come.
"""

from __future__ import annotations

import time

from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from dualarm_sim.simulation.inputs import StreamedReference
from dualarm_sim.names import internal_force_names

from .reference_windows import WindowRefused, internal_force_window, trajectory_window


class ReferenceInbox:
    """The reference windows of one controller node.

    Parameters
    ----------
    node : ControllerNode
        Read for its present (``k_done``, ``epoch_ns``, ``_ahead``), its lock, rejected-input
        counter and idle work; ``node.try_lockstep`` runs after each merge in lockstep.
    window_ahead : int
        Ticks ahead of the present the first knot of a window may lie.
    """

    def __init__(self, node, window_ahead: int):
        self.node = node
        self.window_ahead = window_ahead
        self.reference = StreamedReference(node.dt)
        self.force_names = internal_force_names(node.k_arms)
        self.traj_received_ns = 0  # wall time the newest trajectory window was merged

    def defer(self, data: bytes, handler) -> None:
        """Decode a window and hand it to ``handler``, as two steps of idle work."""
        rejected = self.node.rejected

        def job():
            try:
                msg = deserialize_message(data, JointTrajectory)
            except Exception:  # bytes that do not decode: rejected and counted
                rejected.add("undecodable reference window")
                return
            yield
            handler(msg)

        self.node.idle.add(job)

    def covers(self, k: int) -> bool:
        """Whether the reference (trajectory and F_Id) covers tick k. If not and idle work
        still holds windows, they are applied now and it is asked again."""
        t = k * self.node.dt
        if self.reference.covers(t):
            return True
        idle = self.node.idle
        if not idle.jobs:
            return False
        idle.run_all()
        return self.reference.covers(t)

    def on_trajectory(self, msg: JointTrajectory) -> None:
        node = self.node
        try:
            first, knots = trajectory_window(msg, node.epoch_ns, node.dt_ns)
        except WindowRefused as e:
            node.rejected.add(str(e))
            return
        if first is None or not self.in_time(first, first + len(knots) - 1):
            return
        self._add_trajectory(first, knots)
        if node.lockstep:
            node.try_lockstep()

    def on_force_ref(self, msg: JointTrajectory) -> None:
        node = self.node
        try:
            entries = internal_force_window(msg, self.force_names, node.epoch_ns, node.dt_ns)
        except WindowRefused as e:
            node.rejected.add(str(e))
            return
        if not entries or not self.in_time(entries[0][0], entries[-1][0]):
            return
        self._add_force(entries)
        if node.lockstep:
            node.try_lockstep()

    def take_intra(self, first: int, knots, forces) -> None:
        """A window from the reference of this process (runtime/intra.py), decoded already;
        merged under the same rules as one from the topics."""
        if knots and self.in_time(first, first + len(knots) - 1):
            self._add_trajectory(first, knots)
        if forces and self.in_time(forces[0][0], forces[-1][0]):
            self._add_force(forces)

    def _add_trajectory(self, first: int, knots) -> None:
        with self.node.lock:
            self.reference.add_trajectory(first, knots)
        self.traj_received_ns = time.time_ns()

    def _add_force(self, entries) -> None:
        node = self.node
        with node.lock:
            # Newer windows replace what they cover; points superseded 2 s before the
            # newest tick computed go.
            self.reference.add_internal_force(entries, node.k_done)

    def in_time(self, first: int, last: int) -> bool:
        """Merge a window of ticks first..last? Not one wholly past or too far ahead (counted)."""
        node = self.node
        reason = ("stale reference window" if last <= node.k_done else "reference window too far ahead"
                  if node._ahead(first, self.window_ahead) else None)
        if reason:
            node.rejected.add(reason)
        return not reason
