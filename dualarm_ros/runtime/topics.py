"""The graph's names and QoS profiles: what every node and observer must agree on."""

from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: 1 kHz streams: reliable (compatible with the default QoS of `ros2 topic echo` and of
#: `ros2 bag record`), keep-last 300 (0.3 s), so a recorder can absorb a stall of the
#: machine (with 100, one bench run with 136 ms of machine stalls lost 89 messages). Not
#: deeper: with 1000, Fast DDS's publish blocks for 0.3-2 ms about every 0.76 s (measured
#: with one bare publisher and subscriber; not with 100 or 300).
QOS_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=300,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def qos_reference(graph) -> QoSProfile:
    """Reference windows: reliable and transient-local, deep enough that a late subscriber
    gets every window still ahead of now (horizon / period of them, plus two)."""
    depth = int(math.ceil(graph.reference_horizon / graph.reference_period)) + 2
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: Reader depth of the observers that must not lose a message (the recorder, run_all's
#: monitor): 1 s of a 1 kHz stream, since they compete with the graph for the CPU (with
#: 300, a loaded CI run once missed 91 of 10,000 object states).
OBSERVER_DEPTH = 1000

#: Lockstep start: how long every observer must have been matched before the first step (s).
MATCH_SETTLE_S = 0.3


#: /clock as rosgraph publishes it (reliable, volatile), but kept as deep as the streams on
#: the writer's side: kept 1 deep, a recorder that fell behind for a moment in a fast
#: lockstep lost 21-76 of 10,000 that the middleware could not repair. (A reader's depth is
#: its own: ros2's default readers match it unchanged.)
QOS_CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=300,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def joint_names(k: int) -> list[str]:
    """``arm<i>_joint<j>`` for every joint of every arm (1-based, like the paper)."""
    return [f"arm{i + 1}_joint{j + 1}" for i in range(k) for j in range(2)]


def internal_force_names(k: int) -> list[str]:
    return [f"arm{i + 1}_f{c}" for i in range(k) for c in ("x", "y")]

