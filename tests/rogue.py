"""A rogue publisher for the fault tests: floods the command topic with bad commands.

Usage: python tests/rogue.py SECONDS [RATE_HZ] [TOPIC]
Publishes pre-serialized sensor_msgs/JointState commands at RATE_HZ (default 10 kHz),
cycling through NaN efforts, wrong lengths, unknown joint names, out-of-range efforts
and stale stamps, and prints {"sent": N, "rate_hz": R} as JSON at the end.
"""

import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState


def bad_commands():
    names = [f"arm{i}_joint{j}" for i in (1, 2) for j in (1, 2)]
    now = time.time_ns()
    out = []
    for kind in range(5):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(now, 1_000_000_000)
        m.name = list(names)
        m.effort = [1.0, 2.0, 3.0, 4.0]
        if kind == 0:
            m.effort = [math.nan, 0.0, 0.0, 0.0]
        elif kind == 1:
            m.effort = [1.0, 2.0]
        elif kind == 2:
            m.name = ["arm1_joint1", "arm9_joint1", "arm2_joint1", "arm2_joint2"]
        elif kind == 3:
            m.effort = [1e9, 0.0, 0.0, 0.0]
        else:
            m.header.stamp.sec = 1  # 1970: stale
        out.append(serialize_message(m))
    return out


def main():
    seconds = float(sys.argv[1])
    rate = float(sys.argv[2]) if len(sys.argv) > 2 else 10000.0
    topic = sys.argv[3] if len(sys.argv) > 3 else "/joint_commands"
    # The loop's UDP transport, not rmw's shared memory: over shared memory a reader that
    # falls behind (run_all's monitor, on a loaded machine) made the rogue's own publish
    # wait 2 s at a time (docs/performance.md, transports), and the flood never ended.
    from dualarm_ros.runtime.transport import apply_loop_transport

    apply_loop_transport()
    rclpy.init()
    node = Node("rogue")
    pub = node.create_publisher(JointState, topic, 100)
    msgs = bad_commands()
    # Discovery on a loaded machine can take long: wait for the plant, and say so if it never came.
    end = time.monotonic() + 120
    while pub.get_subscription_count() == 0:
        if time.monotonic() > end:
            print(f"rogue: no subscriber on {topic} within 120 s", file=sys.stderr, flush=True)
            return 1
        time.sleep(0.05)
    period = 1.0 / rate
    sent = 0
    t0 = time.monotonic()
    nxt = t0
    while time.monotonic() - t0 < seconds:
        pub.publish(msgs[sent % len(msgs)])  # bytes: published as they are
        sent += 1
        nxt += period
        delay = nxt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    span = time.monotonic() - t0
    print(json.dumps({"sent": sent, "rate_hz": sent / span}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
