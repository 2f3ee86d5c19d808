"""``python -m dualarm_ros.topic``: list / echo / hz against a live publisher process.

The ROS tests start a small publisher (code below) and the tool as subprocesses on
the test's own ROS_DOMAIN_ID (fixture ``ros_env``); rclpy is never initialised in
the pytest process.  The converter tests at the end need no ROS graph.
"""

import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
TOOL = [sys.executable, "-m", "dualarm_ros.topic"]

# The end of each publisher script: say ready, spin until stopped (SIGINT or the context).
SPIN_UNTIL_STOPPED = r"""
from rclpy.executors import ExternalShutdownException
print('ready', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""

# Publishes a JointState at 20 Hz (reliable, volatile) and one WrenchStamped, once,
# on a reliable + transient_local ("latched") publisher.
PUBLISHER = r"""
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from geometry_msgs.msg import WrenchStamped

rclpy.init()
node = rclpy.create_node('topic_tool_test_pub')
js = JointState()
js.header.stamp.sec = 12
js.header.stamp.nanosec = 345
js.header.frame_id = 'world'
js.name = ['j1', 'j2']
js.position = [1.0, -0.5]
js.velocity = [0.25, 1e-05]
w = WrenchStamped()
w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = 1.5, -2.0, 3.25
w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = 0.0, 0.125, -7.0
pub_js = node.create_publisher(JointState, '/joint_states', 10)
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub_w = node.create_publisher(WrenchStamped, '/wrench', latched)
pub_w.publish(w)
node.create_timer(0.05, lambda: pub_js.publish(js))
""" + SPIN_UNTIL_STOPPED

JOINT_STATE_YAML = """\
header:
  stamp:
    sec: 12
    nanosec: 345
  frame_id: world
name:
- j1
- j2
position:
- 1.0
- -0.5
velocity:
- 0.25
- 1.0e-05
effort: []
---
"""

WRENCH = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
          "wrench": {"force": {"x": 1.5, "y": -2.0, "z": 3.25},
                     "torque": {"x": 0.0, "y": 0.125, "z": -7.0}}}

RATE_LINE = re.compile(r"^average rate: \d+\.\d{3}$")
STATS_LINE = re.compile(r"^\tmin: \d+\.\d{3}s max: \d+\.\d{3}s std dev: \d+\.\d{5}s window: (\d+)$")


class Child:
    """A subprocess whose stdout/stderr lines are pumped into queues (reads with timeouts)."""

    def __init__(self, argv, env):
        self.proc = subprocess.Popen(argv, env=env, cwd=ROOT, text=True, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.out, self.err = queue.Queue(), queue.Queue()
        self.out_lines, self.err_lines = [], []
        for stream, q in ((self.proc.stdout, self.out), (self.proc.stderr, self.err)):
            threading.Thread(target=self._pump, args=(stream, q), daemon=True).start()

    @staticmethod
    def _pump(stream, q):
        for line in stream:
            q.put(line)
        q.put(None)

    def wait_line(self, pattern, timeout, stream="out"):
        """Return the first line (of stdout or stderr) matching ``pattern``; fail on timeout."""
        q, seen = (self.out, self.out_lines) if stream == "out" else (self.err, self.err_lines)
        end = time.monotonic() + timeout
        while True:
            try:
                line = q.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                pytest.fail("no line matching %r on std%s within %s s; got %r"
                            % (pattern, stream, timeout, seen[-5:]))
            if line is None:
                pytest.fail("std%s closed (rc=%s) before a line matching %r; got %r"
                            % (stream, self.proc.poll(), pattern, seen[-5:]))
            seen.append(line)
            if re.search(pattern, line):
                return line

    def rest(self, stream="err"):
        """Everything read so far plus what is left, after the process ended."""
        q, seen = (self.out, self.out_lines) if stream == "out" else (self.err, self.err_lines)
        while True:
            try:
                line = q.get(timeout=2)
            except queue.Empty:
                break
            if line is None:
                break
            seen.append(line)
        return "".join(seen)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


@pytest.fixture
def publisher(ros_env):
    """The publisher process, running and ready; yields the env to start the tool with."""
    pub = Child([sys.executable, "-c", PUBLISHER], ros_env)
    try:
        pub.wait_line(r"^ready$", timeout=15)
        yield ros_env
    finally:
        pub.stop()


def tool(env, *args, timeout=20):
    return subprocess.run(TOOL + list(args), env=env, cwd=ROOT, text=True, capture_output=True,
                          stdin=subprocess.DEVNULL, timeout=timeout)


def echo_field(env, topic, field, *options):
    """What ``echo TOPIC --once --field FIELD [options]`` prints, the tool having succeeded."""
    r = tool(env, "echo", topic, "--once", "--field", field, *options, "--timeout", "15")
    assert r.returncode == 0, r.stderr
    return r.stdout


def body(stdout):
    """The YAML document of the first message (the part before the first ``---`` line)."""
    assert "\n---\n" in "\n" + stdout, stdout
    return yaml.safe_load(stdout.split("---\n")[0])


# ---------------------------------------------------------------------------------- list
@pytest.mark.ros
def test_list_shows_topics_sorted_and_with_types(publisher):
    wanted = {"/joint_states", "/wrench"}
    end = time.monotonic() + 14
    while True:   # loopback discovery usually takes < 0.1 s but was seen to take ~2.6 s
        plain = tool(publisher, "list", "--spin-time", "2")
        assert plain.returncode == 0, plain.stderr
        names = plain.stdout.splitlines()
        if wanted <= set(names) or time.monotonic() > end:
            break
    assert wanted <= set(names), plain.stdout
    assert "/rosout" in names and "/parameter_events" in names
    assert names == sorted(names) and len(names) == len(set(names))

    typed = tool(publisher, "list", "-t", "--spin-time", "4")
    assert typed.returncode == 0, typed.stderr
    lines = typed.stdout.splitlines()
    assert "/joint_states [sensor_msgs/msg/JointState]" in lines
    assert "/wrench [geometry_msgs/msg/WrenchStamped]" in lines
    assert "/rosout [rcl_interfaces/msg/Log]" in lines
    for line in lines:
        assert re.fullmatch(r"/\S+ \[\w+/msg/\w+\]", line), line
    assert [line.split(" ")[0] for line in lines] == sorted(line.split(" ")[0] for line in lines)


# ---------------------------------------------------------------------------------- echo
@pytest.mark.ros
def test_echo_once_discovers_type_and_prints_ros2_yaml(publisher):
    r = tool(publisher, "echo", "/joint_states", "--once", "--timeout", "15")
    assert r.returncode == 0, r.stderr
    assert r.stdout == JOINT_STATE_YAML      # byte for byte what the Jazzy echo prints
    msg = body(r.stdout)
    assert msg == {"header": {"stamp": {"sec": 12, "nanosec": 345}, "frame_id": "world"},
                   "name": ["j1", "j2"], "position": [1.0, -0.5], "velocity": [0.25, 1e-05],
                   "effort": []}
    assert list(msg) == ["header", "name", "position", "velocity", "effort"]
    assert list(msg["header"]) == ["stamp", "frame_id"]
    assert list(msg["header"]["stamp"]) == ["sec", "nanosec"]


@pytest.mark.ros
def test_echo_adapts_qos_to_a_latched_publisher(publisher):
    # The wrench was published once, before the tool started: only a reliable +
    # transient_local subscription (adapted to the publisher) can still get it.
    r = tool(publisher, "echo", "/wrench", "geometry_msgs/msg/WrenchStamped", "--once",
             "--timeout", "10", "--spin-time", "10")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("---\n") == 1 and r.stdout.endswith("\n---\n")
    assert "  frame_id: ''\n" in r.stdout
    msg = body(r.stdout)
    assert msg == WRENCH
    assert list(msg["wrench"]) == ["force", "torque"] and list(msg["wrench"]["force"]) == ["x", "y", "z"]

    # forcing volatile durability loses the historical sample: nothing within the timeout
    r = tool(publisher, "echo", "/wrench", "geometry_msgs/WrenchStamped", "--once",
             "--qos-durability", "volatile", "--timeout", "2", "--spin-time", "10")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""


@pytest.mark.ros
def test_echo_field_selects_submessage_or_scalar(publisher):
    assert echo_field(publisher, "/joint_states", "header.stamp") == "sec: 12\nnanosec: 345\n---\n"
    assert echo_field(publisher, "/wrench", "wrench.force.z") == "3.25\n---\n"
    r = tool(publisher, "echo", "/joint_states", "--once", "--field", "header.nope",
             "--timeout", "15")
    assert r.returncode == 1
    assert "--field header.nope: std_msgs/msg/Header has no field 'nope'" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.ros
def test_echo_field_prints_an_array_as_yaml(publisher):
    """``--field position`` prints ``- 1.0`` lines, as the field reads in the whole message."""
    out = echo_field(publisher, "/joint_states", "position")
    assert out == "- 1.0\n- -0.5\n---\n"
    assert "array(" not in out
    assert yaml.safe_load(out.split("---\n")[0]) == [1.0, -0.5]
    assert echo_field(publisher, "/joint_states", "velocity", "--flow-style") == "[0.25, 1.0e-05]\n---\n"
    assert echo_field(publisher, "/joint_states", "name", "--no-arr") == "'<sequence type: string, length: 2>'\n---\n"


# ---------------------------------------------------------------------------------- hz
@pytest.mark.ros
def test_hz_prints_the_two_line_report(publisher):
    r = tool(publisher, "hz", "/joint_states", "--count", "2", "--window", "5",
             "--timeout", "18", timeout=25)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 4, r.stdout
    for rate, stats in (lines[0:2], lines[2:4]):
        assert RATE_LINE.match(rate), rate
        assert float(rate.split(": ")[1]) > 0
        m = STATS_LINE.match(stats)
        assert m, stats
        assert 1 <= int(m.group(1)) <= 5          # --window bounds the statistics window


def test_the_rate_monitor_counts_a_gap_by_sequence_numbers_and_starts_over_on_a_clock_that_goes_back():
    from dualarm_ros.topic.hz import REPORT_PERIOD_NS, RateMonitor

    m = RateMonitor(window_size=50)
    ms = 1_000_000
    for seq in range(1, 1001):                     # 1 kHz for 1 s
        m.add(seq * ms, seq)
    m.report()                                     # the first report is due a period later
    m.add(1000 * ms + 10 * 1000 * ms, 11000)       # 10 s later, 9999 missed: a gap far wider than the window
    assert len(m.intervals_ns) == 50 and sum(m.intervals_ns) == 50 * ms and sum(m.lost) == 50
    text = m.report()
    assert text.startswith("average rate: 1000.000") and "\tlost: 50 of 50 messages" in text, text
    m.add(5 * ms, 1)                               # the clock went back (another publisher): start over
    assert not m.intervals_ns and m.report() is None
    reports = []
    for seq in range(2, 2 + 3 * REPORT_PERIOD_NS // ms):
        m.add(5 * ms + seq * ms, seq)
        reports.append(m.report())
    assert sum(r is not None for r in reports) >= 2, "the reports did not resume on the new clock"


# A 1 kHz publisher of a small message.
FAST_PUBLISHER = r"""
import rclpy
from std_msgs.msg import Int32
rclpy.init()
node = rclpy.create_node('topic_tool_fast_pub')
pub = node.create_publisher(Int32, '/fast', 10)
msg = Int32()
def send():
    pub.publish(msg)
    msg.data += 1
    if msg.data % 500 == 0:
        print(f'sent {msg.data}', flush=True)
node.create_timer(0.001, send)
""" + SPIN_UNTIL_STOPPED
SENT_LINE = re.compile(r"^sent (\d+)$")
#: Messages the publisher sends while the tool is stopped: far more than the tool's queue
#: (100) and what the transports buffer for a stopped reader (a shared-memory port of 512
#: descriptors, a UDP socket buffer of some 2,000 such small messages) hold together.
SENT_WHILE_STOPPED = 6000
LOST_LINE = re.compile(r"^\tlost: (\d+) of (\d+) messages in the window \([0-9.e+-]+ %\), by the publisher's "
                       r"sequence numbers$")


def _latest_sent(pub) -> int:
    """The publisher's newest count of messages sent, from the lines it printed so far."""
    sent = 0
    while True:
        try:
            line = pub.out.get_nowait()
        except queue.Empty:
            return sent
        if line is None:
            pytest.fail(f"the publisher ended (rc={pub.proc.poll()}): {pub.rest()[-2000:]}")
        pub.out_lines.append(line)
        m = SENT_LINE.match(line.rstrip("\n"))
        sent = int(m.group(1)) if m else sent


@pytest.mark.ros
def test_hz_says_when_it_missed_messages_and_keeps_the_publishers_rate(ros_env):
    """The tool stopped (SIGSTOP) while a 1 kHz publisher sends thousands more than its
    queue of 100 and the transports' buffers hold misses them: a report says how many, by
    the publisher's sequence numbers, and the rate stays the publisher's (from its send
    times) instead of falling with the misses."""
    pub = Child([sys.executable, "-c", FAST_PUBLISHER], ros_env)
    hz = None
    try:
        pub.wait_line(r"^ready$", timeout=15)
        hz = Child(TOOL + ["hz", "/fast", "--window", "100000"], ros_env)
        hz.wait_line(r"^\tmin: ", timeout=30)
        hz.proc.send_signal(signal.SIGSTOP)
        # Not a timing assertion: the tool stays stopped until the publisher has sent
        # SENT_WHILE_STOPPED more, however slowly a loaded machine lets it publish (a fixed
        # 2 s stop lost only 2 in a run where the publisher was starved during it).
        sent = _latest_sent(pub)
        goal = sent + SENT_WHILE_STOPPED
        while sent < goal:
            sent = int(SENT_LINE.match(pub.wait_line(r"^sent \d+$", timeout=60).rstrip("\n")).group(1))
        hz.proc.send_signal(signal.SIGCONT)
        # The first report after the stop may be the one computed before it: the window
        # only grows, so the misses show by a later report.
        end = time.monotonic() + 30
        while True:
            lost = LOST_LINE.match(hz.wait_line(r"^\tlost: ", timeout=30).rstrip("\n"))
            assert lost, hz.out_lines[-3:]
            n_lost, window = int(lost.group(1)), int(lost.group(2))
            if n_lost >= 100 or time.monotonic() > end:
                break
        assert 100 <= n_lost < window, hz.out_lines[-3:]
        rate = float(hz.out_lines[-3].split(": ")[1])
        # Receive times would give at most (window - n_lost) messages over the span; the
        # publisher's numbers give every interval it sent.
        stats = STATS_LINE.match(hz.out_lines[-2].rstrip("\n"))
        assert stats and int(stats.group(1)) == window, hz.out_lines[-3:]
        assert rate > 100.0, hz.out_lines[-3:]
    finally:
        if hz is not None:
            hz.proc.send_signal(signal.SIGCONT)
            hz.stop()
        pub.stop()


@pytest.mark.ros
def test_hz_without_publisher_gives_up_after_timeout(ros_env):
    r = tool(ros_env, "hz", "/no_such_topic", "--count", "1", "--timeout", "1")
    assert r.returncode == 1
    assert r.stdout == "" and "Traceback" not in r.stderr


# ---------------------------------------------------------------------------------- signals
@pytest.mark.ros
@pytest.mark.parametrize("verb, sig", [("echo", signal.SIGINT), ("hz", signal.SIGTERM),
                                       ("wait", signal.SIGINT)],
                         ids=["echo-SIGINT", "hz-SIGTERM", "waiting-SIGINT"])
def test_signal_exits_cleanly_with_status_0(publisher, verb, sig):
    if verb == "echo":
        argv, ready, stream = ["echo", "/joint_states"], r"^---$", "out"
    elif verb == "hz":
        argv, ready, stream = ["hz", "/joint_states"], r"^\tmin: ", "out"
    else:   # still waiting for a publisher that never comes
        argv, ready, stream = ["echo", "/never_published"], r"waiting for a publisher", "err"
    child = Child(TOOL + argv, publisher)
    try:
        child.wait_line(ready, timeout=15, stream=stream)
        child.proc.send_signal(sig)
        rc = child.proc.wait(timeout=10)
        err = child.rest("err")
        assert rc == 0, err
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    finally:
        child.stop()


def test_package_import_loads_nothing_slow():
    # python -m imports the package before __main__ routes the signals: it must be quick
    code = ("import sys, dualarm_ros.topic; "
            "print(sorted(m for m in ('yaml', 'numpy', 'rclpy') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, text=True, capture_output=True,
                       timeout=30)
    assert r.returncode == 0 and r.stdout == "[]\n", r.stderr


# Runs the tool as python -m does, but sends SIGINT to itself the moment PyYAML starts
# loading: one of the slow imports, before main() has installed any handler.
EARLY_SIGINT = r"""
import importlib.abc, os, runpy, signal, sys

class SigintOnYaml(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "yaml":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, SigintOnYaml())
sys.argv = ["dualarm_ros.topic", "list", "--spin-time", "10"]
runpy.run_module("dualarm_ros.topic", run_name="__main__", alter_sys=True)
"""


@pytest.mark.ros
def test_ctrl_c_during_the_slow_imports_exits_cleanly(ros_env):
    r = subprocess.run([sys.executable, "-c", EARLY_SIGINT], env=ros_env, cwd=ROOT, text=True,
                       capture_output=True, stdin=subprocess.DEVNULL, timeout=30)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and "Traceback" not in r.stderr, r.stderr


# ---------------------------------------------------------------------------------- converter
def test_message_to_yaml_converts_numpy_arrays_and_keeps_msg_order():
    from sensor_msgs.msg import Imu
    from dualarm_ros.topic import message_to_data, message_to_yaml

    m = Imu()
    m.header.frame_id = "yes"                       # a YAML 1.1 boolean: must be quoted
    m.orientation_covariance[0] = 0.5              # float64[9] is a numpy array
    d = message_to_data(m)
    assert type(d) is dict and type(d["header"]) is dict
    assert list(d) == list(Imu.get_fields_and_field_types())
    assert d["orientation_covariance"] == [0.5] + [0.0] * 8
    assert all(type(v) is float for v in d["orientation_covariance"])
    text = message_to_yaml(m)
    assert "  frame_id: 'yes'\n" in text
    assert "orientation_covariance:\n- 0.5\n- 0.0\n" in text
    assert "orientation:\n  x: 0.0\n  y: 0.0\n  z: 0.0\n  w: 1.0\n" in text
    assert yaml.safe_load(text)["orientation_covariance"] == [0.5] + [0.0] * 8


def test_message_to_yaml_truncates_like_echo():
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float32MultiArray, String
    from dualarm_ros.topic import DEFAULT_TRUNCATE_LENGTH, format_echo, message_to_yaml

    js = JointState(position=[float(i) for i in range(130)])
    loaded = yaml.safe_load(format_echo(js).split("---\n")[0])
    assert loaded["position"] == [float(i) for i in range(DEFAULT_TRUNCATE_LENGTH)] + ["..."]
    assert len(yaml.safe_load(message_to_yaml(js))["position"]) == 130   # no truncation by default
    assert message_to_yaml(String(data="a" * 130), truncate_length=128) == \
        "data: " + "a" * 128 + "...\n"
    assert message_to_yaml(String(data="")) == "data: ''\n"
    f = Float32MultiArray(data=[0.1, 2.0])                  # array.array('f')
    assert message_to_yaml(f).endswith("data:\n- 0.10000000149011612\n- 2.0\n")
    assert message_to_yaml(f, flow_style=True).endswith("data: [0.10000000149011612, 2.0]\n")
    assert message_to_yaml(js, no_arr=True).splitlines()[-1] == \
        "effort: '<sequence type: double, length: 0>'"


def test_command_line_rejects_bad_arguments(ros_env):
    r = tool(ros_env, "hz", "/x", "--window", "0")
    assert r.returncode == 2 and "positive integer" in r.stderr
    r = tool(ros_env, "echo", "/x", "--qos-reliability", "sometimes")
    assert r.returncode == 2 and "invalid choice" in r.stderr
