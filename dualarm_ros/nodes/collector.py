"""The collector: run_all's collection of ``/object/state`` and ``/controller/state`` as a node
of the composed graph process, and the file it writes at exit.

A node here, so that ``nodes/compose.py`` need not know the launcher; the launcher's
monitor (:mod:`dualarm_ros.launch.monitor`) reads the file with :func:`load_collected`.
"""

from __future__ import annotations

import numpy as np


def collector_node(path, intra=None):
    """run_all's collection of /object/state and /controller/state, as a node of the composed
    graph process (``python -m dualarm_ros.nodes.compose --collect PATH``, what run_all does
    on the sim clock): the streams reach it within the process, and its ``stop()`` writes
    them to ``PATH`` for run_all's summary (:meth:`dualarm_ros.launch.monitor.Monitor.load`).

    Why: a message to another process wakes that process's sleeping reader, which cost the
    graph about 100 us per message here; with run_all's monitor subscribed from its own
    process, /object/state and /controller/state took 33 % of the composed graph's CPU
    (py-spy). Keep-all readers, as the monitor's (:func:`dualarm_ros.runtime.topics.observer_qos`).
    """
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from ..runtime.parameters import hold_use_sim_time
    from ..runtime.rcl import taker
    from ..runtime.topics import observer_qos

    node = Node("run_all_collector")
    hold_use_sim_time(node)
    raw = {"object": [], "state": []}
    if intra is not None:
        # The composed graph on the wall clock (runtime/intra.py): the controller hands over
        # each /controller/state it publishes, a list append instead of a delivery.
        intra.collected = {"state": raw["state"]}
    else:
        qos = observer_qos()
        subs = [(node.create_subscription(Odometry, "object/state", raw["object"].append, qos, raw=True),
                 Odometry, raw["object"]),
                (node.create_subscription(JointState, "controller/state", raw["state"].append, qos, raw=True),
                 JointState, raw["state"])]

    def stop():  # run_nodes calls it before destroying the node
        if intra is None:
            # What the readers still hold: the executor stopped (run_all's SIGINT) before it
            # ran their callbacks. On the sim clock the last tick's /controller/state comes
            # right after the command that lets the plant finish, so it was often still here.
            for sub, cls, out in subs:
                take = taker(sub.handle)
                got = take(cls, True)
                while got is not None:
                    out.append(got[0])
                    got = take(cls, True)
        save_collected(path, raw)

    node.stop = stop
    return node


def save_collected(path, raw: dict) -> None:
    """Serialized messages per key as an .npz (bytes concatenated, with their offsets), atomically."""
    import os

    arrays = {}
    for key, msgs in raw.items():
        arrays[f"{key}_offsets"] = np.cumsum([0] + [len(b) for b in msgs], dtype=np.int64)
        arrays[f"{key}_bytes"] = np.frombuffer(b"".join(msgs), dtype=np.uint8)
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def load_collected(path) -> dict | None:
    """What :func:`save_collected` wrote: key -> list of serialized messages; None if no file."""
    from pathlib import Path

    if not Path(path).exists():
        return None
    with np.load(path) as f:
        out = {}
        for name in f.files:
            if name.endswith("_offsets"):
                key = name[:-len("_offsets")]
                off, data = f[name], f[f"{key}_bytes"].tobytes()
                out[key] = [data[a:b] for a, b in zip(off[:-1], off[1:])]
        return out
