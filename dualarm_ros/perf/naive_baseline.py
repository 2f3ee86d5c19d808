"""The naive baseline the benchmark compares the graph against: ``python -m dualarm_ros.perf.naive_baseline``.

A minimal two-node rclpy pair written the way most rclpy tutorials write it, with the
graph's message types, rate and topology but no physics:

- a **plant** process: a 1 kHz ``create_timer`` publishes ``/joint_states``
  (sensor_msgs/JointState, ``arm1_joint1`` .. ``arm2_joint2``, position, velocity and
  effort, ``header.stamp`` = wall time of publish) and ``/arm1/wrench``, ``/arm2/wrench``
  (geometry_msgs/WrenchStamped); it subscribes to ``/joint_commands``;
- a **controller** process: a 1 kHz ``create_timer`` takes the latest joint state and
  publishes ``/joint_commands`` (sensor_msgs/JointState, constant efforts) carrying that
  state's stamp.

Both spin a ``SingleThreadedExecutor`` with ``spin_once()`` in a ``while rclpy.ok()`` loop
(``--spin global``: ``rclpy.spin_once(node)``, a new wait set per call), default QoS
(depth 10). Measured over one common window of ``--duration`` seconds of wall time, as
the project's bench measures the real graph:

- ``tick_ratio``: controller timer callbacks in the window / nominal (1000 per second);
- ``period_error_ms``: abs(dt - 1 ms) between consecutive controller callbacks
  (``time.monotonic_ns``), p50 / p99 / p999 / max;
- ``latency_ms``: at the plant, receipt of a command minus the stamp it carries (the
  publish time of the state it answers), p50 / p99 / max; a tick that found no new state
  answers the previous one again, and counts with that older stamp, as it would at a plant;
- ``lost_messages``: per topic, messages published with a stamp in the window minus those
  received with a stamp in the window (both sides keep spinning for a grace period), summed;
- ``cpu_percent``: utime + stime of each process (``/proc/<pid>/stat``) over the window,
  percent of one core.

``--json OUT`` writes those figures; :func:`run_baseline` returns them. Children are
``sys.executable`` processes with the parent's environment (``ROS_DOMAIN_ID`` inherited,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` always); they die with the parent.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from dualarm_sim import cli
from dualarm_sim.analysis.metrics import distribution

from ..runtime.process import cpu_ticks, die_with_parent
from dualarm_sim import json_text

PERIOD_NS = 1_000_000
JOINTS = [f"arm{i}_joint{j}" for i in (1, 2) for j in (1, 2)]
WRENCH_TOPICS = ("arm1/wrench", "arm2/wrench")
EXIT_INTERRUPTED = 130
GRACE_S = 0.5        # both sides keep spinning this long after the window, for messages in flight
READY_TIMEOUT_S = 30.0



def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


# ---------------------------------------------------------------------- the two nodes
def _plant_node(window):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    class NaivePlant(Node):
        def __init__(self):
            super().__init__("naive_plant")
            self.pub_js = self.create_publisher(JointState, "joint_states", 10)
            self.pub_w = [self.create_publisher(WrenchStamped, t, 10) for t in WRENCH_TOPICS]
            self.create_subscription(JointState, "joint_commands", self.on_command, 10)
            self.create_timer(0.001, self.on_timer)
            self.window = window
            self.ticks_mono = []
            self.sent = {"/joint_states": 0, "/arm1/wrench": 0, "/arm2/wrench": 0}
            self.received = {"/joint_commands": 0}
            self.latency_ns = []

        def matched(self) -> bool:
            return self.pub_js.get_subscription_count() > 0 and self.count_publishers("joint_commands") > 0

        def on_timer(self):
            mono = time.monotonic_ns()
            now = time.time_ns()
            inside = self.window.contains(now)
            if inside:
                self.ticks_mono.append(mono)
            js = JointState()
            js.name = JOINTS
            js.position = [0.1, 0.2, 0.3, 0.4]
            js.velocity = [0.0, 0.0, 0.0, 0.0]
            js.effort = [1.0, 1.0, 1.0, 1.0]
            _set_stamp(js.header.stamp, time.time_ns())
            self.pub_js.publish(js)
            for topic, pub in zip(WRENCH_TOPICS, self.pub_w):
                w = WrenchStamped()
                w.header.frame_id = "world"
                w.header.stamp = js.header.stamp
                w.wrench.force.x = 1.0
                pub.publish(w)
            if self.window.contains(_stamp_ns(js.header.stamp)):
                for topic in self.sent:
                    self.sent[topic] += 1

        def on_command(self, msg):
            now = time.time_ns()
            stamp = _stamp_ns(msg.header.stamp)
            if self.window.contains(stamp):
                self.received["/joint_commands"] += 1
                self.latency_ns.append(now - stamp)

    return NaivePlant()


def _controller_node(window):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    class NaiveController(Node):
        def __init__(self):
            super().__init__("naive_controller")
            self.create_subscription(JointState, "joint_states", self.on_state, 10)
            for topic in WRENCH_TOPICS:
                self.create_subscription(WrenchStamped, topic, self._on_wrench("/" + topic), 10)
            self.pub = self.create_publisher(JointState, "joint_commands", 10)
            self.create_timer(0.001, self.on_timer)
            self.window = window
            self.latest = None
            self.wrench = {}
            self.ticks_mono = []
            self.sent = {"/joint_commands": 0}
            self.received = {"/joint_states": 0, "/arm1/wrench": 0, "/arm2/wrench": 0}

        def matched(self) -> bool:
            return self.pub.get_subscription_count() > 0 and self.count_publishers("joint_states") > 0

        def on_state(self, msg):
            self.latest = msg
            if self.window.contains(_stamp_ns(msg.header.stamp)):
                self.received["/joint_states"] += 1

        def _on_wrench(self, topic):
            def cb(msg):
                self.wrench[topic] = msg
                if self.window.contains(_stamp_ns(msg.header.stamp)):
                    self.received[topic] += 1
            return cb

        def on_timer(self):
            mono = time.monotonic_ns()
            if self.window.contains(time.time_ns()):
                self.ticks_mono.append(mono)
            state = self.latest
            if state is None:
                return
            cmd = JointState()
            cmd.header.stamp = state.header.stamp
            cmd.name = JOINTS
            cmd.effort = [0.5, -0.5, 0.5, -0.5]
            self.pub.publish(cmd)
            if self.window.contains(_stamp_ns(cmd.header.stamp)):
                self.sent["/joint_commands"] += 1

    return NaiveController()


class _Window:
    """The measurement window [start_ns, end_ns) of wall time, set by the parent once both are ready."""

    def __init__(self):
        self.start_ns = None
        self.end_ns = None

    def set(self, start_ns: int, end_ns: int) -> None:
        self.end_ns = end_ns
        self.start_ns = start_ns

    def contains(self, ns: int) -> bool:
        s = self.start_ns
        return s is not None and s <= ns < self.end_ns


def _periods(ticks_mono) -> dict:
    return distribution([abs((b - a) - PERIOD_NS) / 1e6 for a, b in zip(ticks_mono, ticks_mono[1:])])


def child_main(role: str, out: Path, spin: str) -> int:
    """One process of the pair: spin until told the window, measure, write figures to ``out``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=["--ros-args", "--log-level", "warn"])
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    window = _Window()
    node = _plant_node(window) if role == "plant" else _controller_node(window)

    def read_window():  # the parent writes "start_ns end_ns" on stdin once both children are matched
        line = sys.stdin.readline().split()
        if len(line) == 2:
            window.set(int(line[0]), int(line[1]))

    threading.Thread(target=read_window, daemon=True).start()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    said_ready = False
    try:
        # The tutorial loop. The only extra work per turn: two comparisons.
        while rclpy.ok():
            if spin == "global":
                rclpy.spin_once(node, timeout_sec=0.1)
            else:
                executor.spin_once(timeout_sec=0.1)
            if not said_ready and node.matched():
                said_ready = True
                print("ready", flush=True)
            if window.end_ns is not None and time.time_ns() > window.end_ns + GRACE_S * 1e9:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        figures = {"role": role, "ticks": len(node.ticks_mono), "period_error_ms": _periods(node.ticks_mono),
                   "sent": node.sent, "received": node.received,
                   "window_ns": [window.start_ns, window.end_ns]}
        if role == "plant":
            lat = distribution([v / 1e6 for v in node.latency_ns])
            figures["latency_ms"] = {k: lat[k] for k in ("p50", "p99", "max")}
        out.write_text(json.dumps(figures))
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# ---------------------------------------------------------------------- the parent
def _child_env(env: dict | None) -> dict:
    e = dict(os.environ if env is None else env)
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # a benchmark never leaves loopback
    e.setdefault("PYTHONUNBUFFERED", "1")
    return e


def _stop(children) -> None:
    for p in children:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        deadline = time.monotonic() + 5.0
        for p in children:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        alive = [p for p in children if p.poll() is None]
        if not alive:
            return
        for p in alive:
            p.send_signal(sig)


def _wait_ready(children, stop, timeout: float) -> None:
    """Block until every child printed "ready" (its endpoints matched), or fail."""
    ready = {}

    def watch(name, p):
        for line in p.stdout:
            if line.strip() == "ready":
                ready[name] = True
                return

    threads = [threading.Thread(target=watch, args=(n, p), daemon=True) for n, p in children.items()]
    for t in threads:
        t.start()
    end = time.monotonic() + timeout
    while len(ready) < len(children):
        if stop.get("signal") is not None:
            raise KeyboardInterrupt
        for name, p in children.items():
            if p.poll() is not None:
                raise RuntimeError(f"naive_baseline: child '{name}' exited with code {p.returncode} during start-up")
        if time.monotonic() > end:
            raise RuntimeError(f"naive_baseline: the two nodes did not discover each other within {timeout:g} s "
                               f"(ready: {sorted(ready) or 'none'})")
        time.sleep(0.05)


def run_baseline(duration: float, env: dict | None = None, spin: str = "executor",
                 _stop_flag: dict | None = None) -> dict:
    """Run the naive pair for ``duration`` seconds of measurement and return its figures.

    Returns ``{"tick_ratio", "period_error_ms": {"p50", "p99", "p999", "max"},
    "latency_ms": {"p50", "p99", "max"}, "lost_messages", "cpu_percent": {"plant",
    "controller"}}`` (times in ms, CPU in percent of one core) plus ``"details"`` (per-topic
    counts, the plant's own timer figures).
    """
    stop = _stop_flag if _stop_flag is not None else {}
    child_env = _child_env(env)
    tmp = Path(tempfile.mkdtemp(prefix="naive_baseline_"))
    outs = {r: tmp / f"{r}.json" for r in ("plant", "controller")}
    children = {r: subprocess.Popen([sys.executable, "-m", "dualarm_ros.perf.naive_baseline", "--child", r,
                                     "--child-out", str(outs[r]), "--spin", spin],
                                    env=child_env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                    preexec_fn=die_with_parent)
                for r in ("plant", "controller")}
    cpu = {}
    try:
        _wait_ready(children, stop, READY_TIMEOUT_S)
        start_ns = time.time_ns() + 300_000_000  # a moment for both to read it
        end_ns = start_ns + int(duration * 1e9)
        for p in children.values():
            p.stdin.write(f"{start_ns} {end_ns}\n")
            p.stdin.flush()
        time.sleep(max(0.0, (start_ns - time.time_ns()) / 1e9))
        cpu0 = {r: cpu_ticks(p.pid) for r, p in children.items()}
        t0 = time.monotonic()
        while time.time_ns() < end_ns and stop.get("signal") is None:
            time.sleep(min(0.05, max(0.0, (end_ns - time.time_ns()) / 1e9)))
        span = time.monotonic() - t0
        hz = os.sysconf("SC_CLK_TCK")
        for r, p in children.items():
            c1 = cpu_ticks(p.pid)
            cpu[r] = 100.0 * (c1 - cpu0[r]) / hz / span if c1 is not None and cpu0[r] is not None else float("nan")
        if stop.get("signal") is not None:
            raise KeyboardInterrupt
        for p in children.values():  # they stop by themselves after the grace period
            p.wait(GRACE_S + 10.0)
    except subprocess.TimeoutExpired:
        pass
    finally:
        _stop(list(children.values()))
        for p in children.values():
            for f in (p.stdin, p.stdout):
                try:
                    f.close()
                except OSError:
                    pass
    figures = {r: json.loads(o.read_text()) for r, o in outs.items() if o.exists()}
    for o in outs.values():
        o.unlink(missing_ok=True)
    tmp.rmdir()
    if len(figures) < 2:
        missing = sorted(set(outs) - set(figures))
        raise RuntimeError(f"naive_baseline: no figures from {', '.join(missing)}")
    result = _combine(figures["plant"], figures["controller"], duration, cpu)
    result["details"]["spin"] = spin
    return result


def _combine(plant: dict, ctrl: dict, duration: float, cpu: dict) -> dict:
    lost = {}
    for sender, receiver in ((plant, ctrl), (ctrl, plant)):
        for topic, n in sender["sent"].items():
            lost[topic] = {"sent": n, "received": receiver["received"].get(topic, 0),
                           "lost": n - receiver["received"].get(topic, 0)}
    nominal = duration * 1e9 / PERIOD_NS
    return {"tick_ratio": ctrl["ticks"] / nominal,
            "period_error_ms": ctrl["period_error_ms"],
            "latency_ms": plant["latency_ms"],
            "lost_messages": sum(v["lost"] for v in lost.values()),
            "cpu_percent": {r: cpu.get(r, float("nan")) for r in ("plant", "controller")},
            "details": {"duration_s": duration, "controller_ticks": ctrl["ticks"], "nominal_ticks": nominal,
                        "plant_tick_ratio": plant["ticks"] / nominal,
                        "plant_period_error_ms": plant["period_error_ms"], "per_topic": lost}}


def print_table(r: dict) -> None:
    pe, lat, d = r["period_error_ms"], r["latency_ms"], r["details"]
    rows = [
        ("controller ticks / nominal", f"{d['controller_ticks']} / {d['nominal_ticks']:.0f} = {r['tick_ratio']:.3f}"),
        ("period error p50/p99/p999/max (ms)",
         f"{pe['p50']:.3f} / {pe['p99']:.3f} / {pe['p999']:.3f} / {pe['max']:.3f}"),
        ("state->command latency p50/p99/max (ms)", f"{lat['p50']:.3f} / {lat['p99']:.3f} / {lat['max']:.3f}"),
        ("lost messages (sum)", str(r["lost_messages"])),
    ]
    for topic, v in d["per_topic"].items():
        rows.append((f"  {topic} sent / received", f"{v['sent']} / {v['received']} (lost {v['lost']})"))
    cpu = r["cpu_percent"]
    rows += [("cpu plant / controller (% of a core)", f"{cpu['plant']:.1f} / {cpu['controller']:.1f}"),
             ("plant timer ticks / nominal", f"{d['plant_tick_ratio']:.3f}"),
             ("plant period error p99/max (ms)",
              f"{d['plant_period_error_ms']['p99']:.3f} / {d['plant_period_error_ms']['max']:.3f}")]
    width = max(len(k) for k, _ in rows)
    how = "rclpy.spin_once(node)" if d.get("spin") == "global" else "SingleThreadedExecutor.spin_once()"
    print(f"naive baseline ({d['duration_s']:g} s, {how}, default QoS depth 10):")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    sys.stdout.flush()


#: The examples at the end of ``--help``.
EXAMPLES = [
    'python -m dualarm_ros.perf.naive_baseline --duration 20',
    'python -m dualarm_ros.perf.naive_baseline --spin global --json /tmp/baseline.json',
]


@cli.command
def main(argv=None) -> int:
    ap = cli.parser("python -m dualarm_ros.perf.naive_baseline", __doc__.split("\n")[0], EXAMPLES)
    from .loop_floor import MIN_DURATION_S, MIN_DURATION_WHY

    cli.add_duration(ap, 20.0, "measurement window (s of wall time)", MIN_DURATION_S, MIN_DURATION_WHY)
    ap.add_argument("--json", type=Path, metavar="OUT", help="write the figures as JSON here")
    ap.add_argument("--spin", choices=("executor", "global"), default="executor",
                    help="executor: one SingleThreadedExecutor, spin_once() in a loop; "
                         "global: rclpy.spin_once(node), a new wait set per call")
    ap.add_argument("--child", choices=("plant", "controller"), help=argparse.SUPPRESS)
    ap.add_argument("--child-out", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child_main(args.child, args.child_out, args.spin)

    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        result = run_baseline(args.duration, spin=args.spin, _stop_flag=stop)
    except KeyboardInterrupt:
        print(f"naive_baseline: {signal.Signals(stop['signal']).name}: stopped both children", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RuntimeError as err:
        print(err, file=sys.stderr)
        return 1
    print_table(result)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json_text.dumps(result, indent=2) + "\n")
    ok = all(math.isfinite(v) for v in (result["tick_ratio"], result["latency_ms"]["p50"]))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
