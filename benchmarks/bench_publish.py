"""How long one rclpy ``publish`` takes at 1 kHz: ``python -m benchmarks.bench_publish``.

One publisher process sends pre-serialized ``geometry_msgs/WrenchStamped`` at 1 kHz
(sleeping to each deadline, SCHED_FIFO where allowed) to one subscriber process, with the
graph's QoS (reliable, volatile, keep last ``--depth``), and prints the distribution of
the time spent inside ``publish`` and every publish slower than ``--slow-us``. This is how
the history depth of the 1 kHz topics was chosen (``dualarm_ros.runtime.topics.QOS_STREAM``): at a
depth of 1000, publish blocked for 0.3-2 ms about every 0.76 s on this machine.

Discovery stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``); the domain is
``ROS_DOMAIN_ID`` or a random one in 80-100.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import time

from dualarm_sim import cli
from dualarm_sim.analysis.metrics import distribution
from dualarm_ros.runtime.process import die_with_parent


def _qos(depth: int):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def subscriber(depth: int, seconds: float) -> int:
    import rclpy
    from geometry_msgs.msg import WrenchStamped

    rclpy.init()
    node = rclpy.create_node("bench_publish_sub")
    got = [0]
    node.create_subscription(WrenchStamped, "bench_publish", lambda _b: got.__setitem__(0, got[0] + 1),
                             _qos(depth), raw=True)
    from rclpy.executors import ExternalShutdownException

    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.01)
    except (KeyboardInterrupt, ExternalShutdownException):  # the publisher is done: SIGTERM
        pass
    except Exception:  # noqa: BLE001 - SIGTERM's shutdown mid-wait: rclpy raises RCLError (invalid context)
        if rclpy.ok():
            raise
    print(json.dumps({"received": got[0]}), flush=True)
    rclpy.try_shutdown()
    return 0


def publisher(depth: int, seconds: float, slow_ns: int) -> dict:
    import numpy as np
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(41))
    except (OSError, AttributeError):
        pass
    rclpy.init()
    node = rclpy.create_node("bench_publish_pub")
    pub = node.create_publisher(WrenchStamped, "bench_publish", _qos(depth))
    end = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)
    data = serialize_message(WrenchStamped())
    n = int(round(seconds * 1000))
    cost = np.zeros(n, dtype=np.int64)
    t0 = time.monotonic_ns()
    for k in range(n):
        d = t0 + k * 1_000_000 - time.monotonic_ns()
        if d > 0:
            time.sleep(d / 1e9)
        a = time.perf_counter_ns()
        pub.publish(data)
        cost[k] = time.perf_counter_ns() - a
    rclpy.try_shutdown()
    slow = [(int(k), float(cost[k] / 1e6)) for k in np.nonzero(cost > slow_ns)[0]]
    return {"depth": depth, "publishes": n, "cost_us": {q: v / 1e3 for q, v in distribution(cost).items() if q != "max"},
            "max_us": float(cost.max() / 1e3), "slow": slow}


#: The examples at the end of ``--help``.
EXAMPLES = [
    'python -m benchmarks.bench_publish --depth 300',
    'python -m benchmarks.bench_publish --depth 1000 --duration 5',
]


@cli.command
def main(argv=None) -> int:
    ap = cli.parser("python -m benchmarks.bench_publish", __doc__.split("\n")[0], EXAMPLES)
    ap.add_argument("--depth", type=int, default=300, help="history depth (the graph's)")
    ap.add_argument("--sub-depth", type=int, help="the subscriber's depth, if not --depth (the recorder's is "
                    "record.DEPTH; default: --depth)")
    cli.add_duration(ap, 15.0, "seconds of publishing", 1.0, "a p99.9 of the 1 kHz publishes' cost needs 1000 of them")
    ap.add_argument("--slow-us", type=float, default=300.0, help="list publishes slower than this")
    ap.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role == "sub":
        return subscriber(args.depth, args.duration)
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randrange(80, 101)))
    os.environ.update(env)
    sub_depth = args.depth if args.sub_depth is None else args.sub_depth
    sub = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_publish", "--role", "sub", "--depth",
                            str(sub_depth), "--duration", str(args.duration + 35.0)], env=env,
                           stdout=subprocess.PIPE, text=True, preexec_fn=die_with_parent)
    try:
        out = publisher(args.depth, args.duration, int(args.slow_us * 1000))
    finally:
        sub.terminate()
        sub.communicate(timeout=30)
    c = out["cost_us"]
    print(f"publish at 1 kHz, depth {args.depth} (subscriber {sub_depth}), {out['publishes']} publishes: "
          f"p50 {c['p50']:.1f} us, "
          f"p99 {c['p99']:.1f} us, p99.9 {c['p999']:.1f} us, max {out['max_us']:.0f} us")
    slow = out["slow"]
    print(f"slower than {args.slow_us:g} us: {len(slow)}" + (": " + ", ".join(
        f"#{k} {ms:.2f} ms" for k, ms in slow[:30]) if slow else ""))
    if len(slow) > 2:
        gaps = sorted(b[0] - a[0] for a, b in zip(slow, slow[1:]))
        print(f"  median gap between them: {gaps[len(gaps) // 2]} publishes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
