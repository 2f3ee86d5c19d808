"""Messages of another layout than the graph's own, checked in full (the slow path).

The 1 kHz streams are read in place when they carry the graph's own layout (:mod:`.cdr`);
anything else is decoded here, with every way it can be wrong counted by reason.
"""

from __future__ import annotations

from .diagnostics import finite


def by_name(names, columns, name_index: dict, rejected, where: str = "") -> list | None:
    """``columns`` (sequences in the order of ``names``, as long as ``name_index``) in the
    node's joint order, or None for an unknown or repeated name, counted in ``rejected``
    (``where`` ends the reason: ``" in joint_states"``)."""
    n = len(name_index)
    out = [[0.0] * n for _ in columns]
    seen = 0  # a bit per joint
    for j, name in enumerate(names):
        i = name_index.get(name)
        if i is None:
            rejected.add(f"unknown joint name{where}")
            return None
        for o, c in zip(out, columns):
            o[i] = c[j]
        seen |= 1 << i
    if seen != (1 << n) - 1:  # n known names: one came twice
        rejected.add(f"duplicate joint name{where}")
        return None
    return out


def decoded(data: bytes, msg_type, rejected, topic: str):
    """``data`` deserialized as ``msg_type``, or None counted as undecodable on ``topic``."""
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(data, msg_type)
    except Exception:
        rejected.add(f"undecodable message on {topic}")
        return None


def wrench_force(msg, rejected) -> tuple[float, float] | None:
    """(fx, fy) of a WrenchStamped, or None for a non-finite force (counted)."""
    f = msg.wrench.force
    if not finite((f.x, f.y, f.z)):
        rejected.add("NaN or Inf in wrench")
        return None
    return f.x, f.y
