"""A test-side observer: listens to the graph for a while and prints what it saw as JSON.

Usage: python tests/graph_probe.py SECONDS [--publish-bad] [--rates] [--until-hold]
Records topic types and the last plant and controller diagnostics (which carry the
object position); with ``--rates`` also counts messages on two 1 kHz topics (raw); with
``--until-hold`` it listens on (up to 10 s) until the plant reports its safe hold. The
plant's diagnostics are also kept as a timeline, for a failing test to print. On two
cores every extra 1 kHz subscriber costs the graph real CPU, so the probe keeps few.
"""

import json
import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

TOPICS = {"/joint_states": JointState, "/arm1/wrench": None, "/arm2/wrench": None,
          "/object/state": Odometry, "/joint_commands": JointState,
          "/effort_controller/commands": Float64MultiArray, "/controller/state": JointState}


def main():
    seconds = float(sys.argv[1])
    bad = "--publish-bad" in sys.argv
    rclpy.init()
    node = Node("graph_probe")
    from geometry_msgs.msg import WrenchStamped
    types = dict(TOPICS, **{"/arm1/wrench": WrenchStamped, "/arm2/wrench": WrenchStamped})
    counts = {t: 0 for t in types}
    first = {}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

    def counter(topic):
        def cb(_msg):
            counts[topic] += 1
            first.setdefault(topic, time.monotonic())
        return cb

    if "--rates" in sys.argv:
        for topic in ("/joint_states", "/joint_commands"):
            node.create_subscription(types[topic], topic, counter(topic), qos, raw=True)
    diag = {}
    positions = []
    timeline = []  # (seconds since start, mode, steps, commands accepted) per plant status

    def on_diag(m):
        for s in m.status:
            values = {kv.key: kv.value for kv in s.values}
            values["_level"] = int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level)
            values["_message"] = s.message
            diag[s.name] = values
            if "object_x_m" in values:
                positions.append((float(values["object_x_m"]), float(values["object_y_m"])))
            if s.name == "dualarm/plant":
                timeline.append((round(time.monotonic() - t0, 3), values.get("mode"), values.get("steps"),
                                 values.get("commands_accepted")))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    pub = node.create_publisher(JointState, "/joint_commands", qos) if bad else None
    pub_js = node.create_publisher(JointState, "/joint_states", qos) if bad else None
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    t0 = time.monotonic()
    sent = 0
    # Discovery of a new participant occasionally waits for the next announcement (~3 s),
    # so without the plant's diagnostics yet the probe listens up to 10 s longer.
    until_hold = "--until-hold" in sys.argv

    def waiting():
        plant = diag.get("dualarm/plant")
        return plant is None or (until_hold and plant.get("mode") != "hold")

    while time.monotonic() - t0 < seconds or (waiting() and time.monotonic() - t0 < seconds + 10.0):
        ex.spin_once(timeout_sec=0.01)
        matched = bad and pub.get_subscription_count() > 0 and pub_js.get_subscription_count() > 0
        if matched and time.monotonic() - t0 > seconds / 3 and sent < 40:
            names = [f"arm{i}_joint{j}" for i in (1, 2) for j in (1, 2)]
            kinds = [(names, [float("nan")] * 4), (names, [1.0] * 3), (["bogus"] * 4, [0.0] * 4),
                     (names, [1e9] * 4)]
            nm, eff = kinds[sent % 4]
            m = JointState(name=nm, effort=eff)
            m.header.stamp = node.get_clock().now().to_msg()
            pub.publish(m)
            stale = JointState(name=names, effort=[0.0] * 4)  # stamp 0: stale
            pub.publish(stale)
            pub_js.publish(JointState(name=names, position=[float("inf")] * 4, velocity=[0.0] * 4))
            sent += 1
    rates = {t: (counts[t] / max(1e-9, time.monotonic() - first[t])) if t in first else 0.0 for t in counts}
    obj = {"x": positions[-1][0], "y": positions[-1][1]} if positions else {}
    finite = all(math.isfinite(v) for p in positions for v in p)
    out = {"counts": counts, "rates": rates, "types": {n: t for n, t in node.get_topic_names_and_types()},
           "diagnostics": diag, "object": obj, "finite": finite and bool(positions), "bad_sent": sent,
           "plant_timeline": timeline}
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
