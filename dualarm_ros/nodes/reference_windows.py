"""The reference node's windows, as the controller node reads them.

``/reference/trajectory`` and ``/reference/internal_force`` (trajectory_msgs/JointTrajectory)
carry 0.2 s windows of x_d(t) and F_Id on the control grid (see
``msg_docs/reference_trajectory.md``). These functions check a window and turn it into the
ticks and values :class:`dualarm_sim.inputs.StreamedReference` merges, or name why it is
refused; they hold no state, so the node stays a thin shell around them.
"""

from __future__ import annotations

from ..runtime.diagnostics import finite
from ..runtime.stamps import duration_to_ns, stamp_to_ns

TRAJECTORY_NAMES = ["object_x", "object_y"]


class WindowRefused(ValueError):
    """A window that is not merged; ``str()`` is the reason counted on ``/diagnostics``."""


def trajectory_window(msg, epoch_ns: int, dt_ns: int) -> tuple[int | None, list]:
    """``(first tick, knots)`` of a trajectory window, each knot ``(x_d, xd_d, xdd_d)``
    (``(None, [])`` for a window without points, which merges nothing).

    The knots must lie on the control grid at consecutive ticks, with two finite values in
    each of positions, velocities and accelerations.
    """
    if list(msg.joint_names) != TRAJECTORY_NAMES:
        raise WindowRefused("unknown joint names in reference/trajectory")
    base = stamp_to_ns(msg.header.stamp) - epoch_ns
    knots = []
    first = None
    for j, p in enumerate(msg.points):
        if len(p.positions) != 2 or len(p.velocities) != 2 or len(p.accelerations) != 2:
            raise WindowRefused("wrong array lengths in reference/trajectory")
        vals = (*p.positions, *p.velocities, *p.accelerations)
        if not finite(vals):
            raise WindowRefused("NaN or Inf in reference/trajectory")
        idx, rem = divmod(base + duration_to_ns(p.time_from_start), dt_ns)
        if rem:
            raise WindowRefused("reference knots off the control grid")
        if first is None:
            first = idx
        elif idx != first + j:
            raise WindowRefused("reference knots not consecutive")
        knots.append(((p.positions[0], p.positions[1]), (p.velocities[0], p.velocities[1]),
                      (p.accelerations[0], p.accelerations[1])))
    return first, knots


def internal_force_window(msg, names: list[str], epoch_ns: int, dt_ns: int) -> list[tuple[int, tuple]]:
    """``[(tick, F_Id), ...]`` of an internal-force window; each point holds until the next.

    ``names`` are the node's F_Id components (:func:`dualarm_ros.runtime.topics.internal_force_names`);
    every point has that many finite efforts, in strictly increasing time order. A window
    without points gives ``[]``.
    """
    if list(msg.joint_names) != names:
        raise WindowRefused("unknown joint names in reference/internal_force")
    base = stamp_to_ns(msg.header.stamp) - epoch_ns
    entries = []
    for p in msg.points:
        if len(p.effort) != len(names) or not finite(p.effort):
            raise WindowRefused("bad effort array in reference/internal_force")
        k = (base + duration_to_ns(p.time_from_start)) // dt_ns
        if entries and k <= entries[-1][0]:
            raise WindowRefused("F_Id points out of time order")
        entries.append((k, tuple(p.effort)))
    return entries
