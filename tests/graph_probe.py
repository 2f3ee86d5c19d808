"""A test-side observer: the graph seen from outside, one JSON line per thing seen.

Usage: python tests/graph_probe.py [--rates] [--publish-bad] [--max-seconds S]

Prints, as it receives them, every ``/diagnostics`` status as one JSON line
``{"t": monotonic s, "name", "level", "message", "values": {key: value}}``. With
``--rates`` it also counts messages on two 1 kHz topics (raw), and with ``--rates`` or
``--publish-bad`` it prints every 0.5 s a record ``{"t", "name": "_graph", "types":
{topic: [type]}, "counts": {topic: n}, "bad_sent": n}``. With ``--publish-bad``, once the
plant's and the controller's subscriptions are matched, it publishes every 50 ms a bad
command of each kind (NaN, wrong length, unknown joint, out of range; each with a stale
one) and a non-finite joint state, until it is stopped: a subscriber matches a new writer
a moment after the writer sees it, so a fixed burst could be lost. It runs until SIGINT
or SIGTERM, or for ``--max-seconds`` (default 900).

The test reads the lines as they come (``tests/graph_wait.py``, :class:`Observer`) and
waits for what it needs, so this process's own discovery is part of that wait. On two
cores every extra 1 kHz subscriber costs the graph real CPU, so the probe keeps few.
"""

import argparse
import json
import signal
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

TOPICS = {"/joint_states": JointState, "/arm1/wrench": WrenchStamped, "/arm2/wrench": WrenchStamped,
          "/object/state": Odometry, "/joint_commands": JointState,
          "/effort_controller/commands": Float64MultiArray, "/controller/state": JointState}
NAMES = [f"arm{i}_joint{j}" for i in (1, 2) for j in (1, 2)]
BAD_KINDS = [(NAMES, [float("nan")] * 4), (NAMES, [1.0] * 3), (["bogus"] * 4, [0.0] * 4), (NAMES, [1e9] * 4)]


def emit(record: dict) -> None:
    print(json.dumps(record), flush=True)


def level_of(s) -> int:
    return int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", action="store_true")
    ap.add_argument("--publish-bad", action="store_true")
    ap.add_argument("--max-seconds", type=float, default=900.0)
    args = ap.parse_args()
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    rclpy.init()
    node = Node("graph_probe")
    counts = {t: 0 for t in TOPICS}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

    def counter(topic):
        def cb(_msg):
            counts[topic] += 1
        return cb

    if args.rates:
        for topic in ("/joint_states", "/joint_commands"):
            node.create_subscription(TOPICS[topic], topic, counter(topic), qos, raw=True)

    def on_diag(m):
        now = time.monotonic()
        for s in m.status:
            emit({"t": now, "name": s.name, "level": level_of(s), "message": s.message,
                  "values": {kv.key: kv.value for kv in s.values}})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    pub = node.create_publisher(JointState, "/joint_commands", qos) if args.publish_bad else None
    pub_js = node.create_publisher(JointState, "/joint_states", qos) if args.publish_bad else None
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    t_end = time.monotonic() + args.max_seconds
    next_report = next_bad = time.monotonic()
    sent = 0
    try:
        while not stop["now"] and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            if (args.publish_bad and now >= next_bad and pub.get_subscription_count() > 0
                    and pub_js.get_subscription_count() > 0):
                next_bad = now + 0.05
                nm, eff = BAD_KINDS[sent % len(BAD_KINDS)]
                m = JointState(name=nm, effort=eff)
                m.header.stamp = node.get_clock().now().to_msg()
                pub.publish(m)
                pub.publish(JointState(name=NAMES, effort=[0.0] * 4))  # stamp 0: stale
                pub_js.publish(JointState(name=NAMES, position=[float("inf")] * 4, velocity=[0.0] * 4))
                sent += 1
            if (args.rates or args.publish_bad) and now >= next_report:
                next_report = now + 0.5
                emit({"t": now, "name": "_graph", "types": {n: t for n, t in node.get_topic_names_and_types()},
                      "counts": dict(counts), "bad_sent": sent})
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
