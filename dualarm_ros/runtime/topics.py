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

#: The same streams on the sim clock (lockstep): reliable, keep all. A writer keeps every
#: sample until every reliable reader has it, and a keep-all reader (the recorder, run_all's
#: monitor: :data:`QOS_OBSERVER`) keeps every sample until it is taken, so an observer that
#: falls behind a graph running faster than real time loses nothing: once Fast DDS's
#: resource limit is reached (about 10,000 samples unacknowledged), publish waits for it
#: (:func:`dualarm_ros.runtime.rcl.publish_waiting`). Keep-last readers (``ros2 topic echo``) are not waited for.
#: Measured with one writer at 4,300 messages/s and a reader stalling 0.3 s every 2,000:
#: keep last 300 / 1000 lost 2,626 of 20,000; keep all on both sides lost none, at the same
#: rate (longest publish 3.1 ms).
QOS_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=300,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def stream_qos(lockstep: bool) -> QoSProfile:
    """The 1 kHz streams' QoS: :data:`QOS_LOCKSTEP` on the sim clock, else :data:`QOS_STREAM`."""
    return QOS_LOCKSTEP if lockstep else QOS_STREAM


def qos_reference(graph) -> QoSProfile:
    """Reference windows: reliable and transient-local, deep enough that a late subscriber
    gets every window still ahead of now (horizon / period of them, plus two)."""
    depth = int(math.ceil(graph.reference_horizon / graph.reference_period)) + 2
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: Reader depth of the observers that must not lose a message (the recorder, run_all's
#: monitor): 1 s of a 1 kHz stream, since they compete with the graph for the CPU (with
#: 300, a loaded CI run once missed 91 of 10,000 object states). Their readers keep all
#: (:data:`QOS_OBSERVER`), so this is only the depth they ask for.
OBSERVER_DEPTH = 1000


def observer_qos(durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    """The readers of the observers that must not lose a message: reliable, keep all (a
    sample stays until it is taken; on the sim clock the graph then waits for them, see
    :data:`QOS_LOCKSTEP`)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=OBSERVER_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)

#: Lockstep start: how long every observer must have been matched before the first step (s).
#: DDS matching is not symmetric: a writer sees a reader before that reader has matched it.
#: With keep-last streams a volatile reader that matched late started past the first samples
#: (measured: a recorder or monitor missing the first ~50 states), hence a 0.3 s wait. With
#: the keep-all lockstep streams (:data:`QOS_LOCKSTEP`) a reader gets every sample written
#: after the writer saw it (12 of 12 trials from sequence 1 with the writer publishing the
#: moment it saw the reader; keep last: one of 6 started at 23), so no wait is needed.
MATCH_SETTLE_S = 0.0

#: Lockstep start: the plant offers state 0 again this often until the first command, for a
#: controller whose own writers had not yet seen every observer (s).
REOFFER_S = 0.02


#: /clock, published by the lockstep plant only: reliable like rosgraph's, but keep all
#: (:data:`QOS_LOCKSTEP`), so the recorder gets every step's clock however far it lags.
#: rclpy's use_sim_time subscribers (best effort, depth 1) take the newest.
QOS_CLOCK = QOS_LOCKSTEP


#: The recorder's node name (``dualarm_ros.record``); run_all's lockstep waits for it (``recorder``).
RECORDER_NODE = "/recorder"

# The names of the graph's named vectors live in the library (dualarm_sim/names.py).

