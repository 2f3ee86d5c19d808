"""The reference node's windows, as the controller node reads them.

``/reference/trajectory`` and ``/reference/internal_force`` (trajectory_msgs/JointTrajectory)
carry 0.2 s windows of x_d(t) and F_Id on the control grid (see
``msg_docs/reference_trajectory.md``). These functions check a window and turn it into the
ticks and values :class:`dualarm_sim.simulation.inputs.StreamedReference` merges, or name why it is
refused; they hold no state, so the node stays a thin shell around them. The ``*_bytes``
forms read the serialized window (a raw subscription) with the same result.
"""

from __future__ import annotations

import math
import struct

from ..runtime.diagnostics import finite
from ..runtime.stamps import NS_PER_S, duration_to_ns, stamp_to_ns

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

    ``names`` are the node's F_Id components (:func:`dualarm_sim.names.internal_force_names`);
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


# ------------------------------------------------------------------ serialized windows
# A window is read straight from its CDR bytes when it has the layout the reference node
# sends (trajectory: 2 positions, 2 velocities, 2 accelerations, no effort; internal force:
# the efforts only), one struct per point, and passes every check above. Anything else
# (another layout, a window to refuse, bytes that are no message) goes through rclpy's
# deserialization and the functions above, so the result, or the refusal, is theirs.
# Bytes after the message are ignored, as rclpy's deserialization ignores them (its own
# serializer leaves 4-12 there). A 20-knot window: 18 µs here, against 0.23 ms for
# deserialize_message and trajectory_window (best of 40 runs each).

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
#: A trajectory point by the alignment (mod 8) of its start in the CDR payload: the
#: array lengths (2, 2, 2, 0), the six values, time_from_start (sec, nanosec).
_TRAJECTORY_POINT = {0: struct.Struct("<I4x2dI4x2dI4x2dIiI"), 4: struct.Struct("<I2dI4x2dI4x2dIiI")}
_FORCE_POINT = {}


class _Other(Exception):
    """Not the layout the fast reader takes: decode in full."""


def trajectory_window_bytes(data: bytes, dt_ns: int) -> tuple[int, int | None, list]:
    """``(stamp_ns, first tick, knots)`` of a serialized trajectory window, ticks counted
    from its own stamp: ``trajectory_window(msg, stamp_ns, dt_ns)`` of the message.

    Raises :class:`WindowRefused` as that does, and for bytes that are no JointTrajectory.
    """
    try:
        return _trajectory_fast(data, dt_ns, False)
    except (_Other, struct.error):
        msg = _deserialize(data, "reference/trajectory")
        stamp = stamp_to_ns(msg.header.stamp)
        return (stamp, *trajectory_window(msg, stamp, dt_ns))


def trajectory_positions_bytes(data: bytes, dt_ns: int) -> tuple[int, int | None, list]:
    """``(stamp_ns, first tick, [x_d, ...])``: :func:`trajectory_window_bytes` with only the
    positions of its knots (what the viz node draws), after the same checks."""
    try:
        return _trajectory_fast(data, dt_ns, True)
    except (_Other, struct.error):
        stamp, first, knots = trajectory_window_bytes(data, dt_ns)
        return stamp, first, [x for x, _v, _a in knots]


def _trajectory_fast(data: bytes, dt_ns: int, positions_only: bool):
    """:func:`trajectory_window_bytes` for a window in the reference node's layout that
    passes every check, else :class:`_Other` (or ``struct.error``)."""
    stamp, count, o = _read_head(data, TRAJECTORY_NAMES)
    knots = []
    first = None
    total = 0.0  # finite if every value is (an overflow only sends it the long way)
    for j in range(count):
        p = _TRAJECTORY_POINT[(o - 4) % 8]
        n1, x0, x1, n2, v0, v1, n3, a0, a1, n4, sec, nsec = p.unpack_from(data, o)
        o += p.size
        idx, rem = divmod(sec * NS_PER_S + nsec, dt_ns)
        if j == 0:
            first = idx
        if not (n1 == n2 == n3 == 2 and n4 == 0) or rem or idx != first + j:
            raise _Other
        total += x0 + x1 + v0 + v1 + a0 + a1
        knots.append((x0, x1) if positions_only else ((x0, x1), (v0, v1), (a0, a1)))
    if not math.isfinite(total):
        raise _Other
    return stamp, first, knots


def internal_force_window_bytes(data: bytes, names: list[str], dt_ns: int) -> tuple[int, list[tuple[int, tuple]]]:
    """``(stamp_ns, entries)`` of a serialized internal-force window, ticks counted from its
    own stamp: ``internal_force_window(msg, names, stamp_ns, dt_ns)`` of the message.

    Raises :class:`WindowRefused` as that does, and for bytes that are no JointTrajectory.
    """
    try:
        stamp, count, o = _read_head(data, names)
        n = len(names)
        points = _FORCE_POINT.get(n)
        if points is None:  # the lengths (0, 0, 0, n), the efforts, time_from_start
            points = _FORCE_POINT[n] = {0: struct.Struct(f"<4I{n}diI"), 4: struct.Struct(f"<4I4x{n}diI")}
        entries = []
        for _ in range(count):
            p = points[(o - 4) % 8]
            v = p.unpack_from(data, o)
            o += p.size
            effort = v[4:4 + n]
            k = (v[-2] * NS_PER_S + v[-1]) // dt_ns
            if v[:4] != (0, 0, 0, n) or not finite(effort) or (entries and k <= entries[-1][0]):
                raise _Other
            entries.append((k, effort))
        return stamp, entries
    except (_Other, struct.error):
        msg = _deserialize(data, "reference/internal_force")
        stamp = stamp_to_ns(msg.header.stamp)
        return stamp, internal_force_window(msg, names, stamp, dt_ns)


def _read_head(data: bytes, names: list[str]) -> tuple[int, int, int]:
    """``(stamp_ns, point count, offset of the first point)`` of a serialized
    JointTrajectory with joint names ``names``, else :class:`_Other`."""
    if data[:4] != b"\x00\x01\x00\x00":  # CDR, little endian
        raise _Other
    sec, nsec = _STAMP.unpack_from(data, 4)
    _frame, o = _read_string(data, 12)
    o += -o % 4
    (n,) = _U32.unpack_from(data, o)
    o += 4
    got = []
    for _ in range(n):
        o += -o % 4
        name, o = _read_string(data, o)
        got.append(name)
    if got != names:
        raise _Other
    o += -o % 4
    (count,) = _U32.unpack_from(data, o)
    return sec * NS_PER_S + nsec, count, o + 4


def _read_string(data: bytes, o: int) -> tuple[str, int]:
    """A CDR string at ``o`` (4-aligned) and the offset after it, if it is a plain one
    (NUL-terminated, no NUL inside, UTF-8), else :class:`_Other`."""
    (n,) = _U32.unpack_from(data, o)
    raw = data[o + 4:o + 4 + n]
    if n == 0 or len(raw) != n or raw[-1] != 0 or 0 in raw[:-1]:
        raise _Other
    try:
        return raw[:-1].decode(), o + 4 + n
    except UnicodeDecodeError:
        raise _Other from None


def _deserialize(data: bytes, topic: str):
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    try:
        return deserialize_message(data, JointTrajectory)
    except Exception as err:  # rclpy raises several types for bytes that do not convert
        raise WindowRefused(f"undecodable message on {topic}") from err
