"""Faults the graph must survive: real node processes, each test on its own ROS_DOMAIN_ID
with loopback-only discovery (fixture ``ros_env``). Speed is reported, never asserted."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
HERE = Path(__file__).parent
PY = sys.executable


def launch(args, env):
    return subprocess.Popen([PY, "-m", "dualarm_ros.run_all", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def read_until(proc, pattern, timeout):
    """Lines of ``proc`` until one matches ``pattern`` (returns the lines read so far)."""
    lines = []
    end = time.monotonic() + timeout
    rx = re.compile(pattern)
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if rx.search(line):
            return lines
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s:\n{''.join(lines)[-3000:]}")


def plant_time_reached(seconds):
    """A progress-line pattern for plant time >= seconds (whole seconds)."""
    return rf"^t = +([{int(seconds)}-9]|[1-9][0-9])\.\d+ s"


def child_pid(parent, pattern, timeout=30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kids = subprocess.run(["pgrep", "-P", str(parent), "-f", pattern], capture_output=True,
                              text=True).stdout.split()
        if kids:
            return int(kids[0])
        time.sleep(0.2)
    raise AssertionError(f"no child of {parent} matching {pattern}")


def finish(proc, timeout):
    try:
        rest, _ = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return rest


def test_controller_sigkill_watchdog_holds_then_restart_recovers(ros_env, tmp_path):
    """SIGKILL the controller mid-run: the plant's watchdog holds within 10 ms of plant time
    and the object stays put; with --restart the new controller re-acquires the state and
    tracking recovers; run_all reports the recovery time."""
    ra = launch(["--clock", "wall", "--duration", "12", "--restart", "controller", "--output", str(tmp_path)],
                ros_env)
    try:
        lines = read_until(ra, plant_time_reached(4), 90)
        os.kill(child_pid(ra.pid, "dualarm_ros.nodes.controller"), signal.SIGKILL)
        out = "".join(lines) + finish(ra, 120)
    finally:
        if ra.poll() is None:
            ra.kill()
    print(out)
    assert ra.returncode == 0, out[-3000:]
    assert "child 'controller' exited with code -9" in out and "restarting it" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    (ev,) = [e for e in summary["child_events"] if e["child"] == "controller"]
    assert ev["action"] == "restarted"
    assert 0 < ev["commanding_again_after_s"] < 8.0, ev
    assert ev["recovery_time_s"] < 8.0, ev
    plant = summary["plant_diagnostics"]
    assert int(plant["watchdog_engagements"]) >= 1
    # The plant's own account: the hold began 10 ms of plant time after its last valid command.
    assert abs(float(plant["hold_after_last_command_ms"]) - 10.0) < 1e-6, plant
    # An independent observer: run_all's monitor saw the controller's last output shortly
    # before the hold (it can miss the last few ms a SIGKILLed process had in flight).
    hold_from = [float(t) for t in re.findall(r"no valid command for \d+ periods at t = ([0-9.]+) s", out)]
    after = [h for h in hold_from if h > ev["last_command_s"] - 1e-9]
    assert after, (hold_from, ev)
    assert 0.010 <= min(after) - ev["last_command_s"] <= 0.05, (min(after), ev)
    moved = [float(m) for m in re.findall(r"the object moved ([0-9.]+) mm during it", out)]
    assert moved and max(moved) < 30.0, moved  # gravity compensation plus damping: it stays put
    assert plant["mode"] == "command"


def test_machine_stall_is_caught_up_with_the_loop_closed(ros_env, tmp_path):
    """Plant and controller both stopped for 60 ms (SIGSTOP, as when the machine stalls).
    The plant catches up state by state, waiting up to graph.catch_up_wait for each answer,
    and the controller answers each late state: the missed ticks get their own commands and
    the watchdog (10 ms) does not engage. With graph.catch_up_wait = 0 the same stall
    engaged it in 2 of 2 runs (the plant ran the missed ticks on the held command)."""
    ra = launch(["--clock", "wall", "--duration", "7", "--output", str(tmp_path)], ros_env)
    try:
        lines = read_until(ra, plant_time_reached(3), 90)
        t_seen = float(re.match(r"^t = +([0-9.]+) s", lines[-1]).group(1))
        pids = [child_pid(ra.pid, f"dualarm_ros.nodes.{n}") for n in ("plant", "controller")]
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        time.sleep(0.06)
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
        out = "".join(lines) + finish(ra, 120)
    finally:
        if ra.poll() is None:
            ra.kill()
    assert ra.returncode == 0, out[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    ctrl = summary["controller_diagnostics"]
    assert int(ctrl["late_states_answered"]) >= 40, ctrl  # of the ~60 states of the stall
    # The progress line is at most ~1 s old when the stall begins: no hold began in that span.
    holds = [float(t) for t in re.findall(r"no valid command for \d+ periods at t = ([0-9.]+) s", out)]
    assert not [h for h in holds if t_seen <= h <= t_seen + 2.0], (t_seen, holds)


def test_recovery_is_measured_from_the_controllers_last_tick_not_from_when_death_was_seen():
    """run_all notices a death late (its plant time lags the stream by tens of ms): the
    recovery figures still start at the controller's last tick before the pause."""
    import numpy as np

    from dualarm_ros.run_all import recovery

    dt = 0.001
    t = np.concatenate([np.arange(0, 4.339 + 1e-9, dt), np.arange(5.6, 8.0, dt)])
    e = np.where((t > 5.6) & (t < 6.1), 5e-3, 1e-5)[:, None] * np.ones((1, 2))
    ev = recovery({"child": "controller", "died_at_s": 4.288}, {"t": t, "e": e}, dt)
    assert ev["last_command_s"] == pytest.approx(4.339)
    assert ev["commanding_again_after_s"] == pytest.approx(5.6 - 4.339)
    assert ev["recovery_time_s"] == pytest.approx(6.1 - 4.339, abs=2 * dt)


def test_plant_killed_controller_stops_and_reports_error(ros_env):
    """Without the plant the controller sees its state go stale, stops commanding and
    reports ERROR on /diagnostics."""
    epoch = time.time_ns() + int(4e9)
    procs = {n: subprocess.Popen([PY, "-m", f"dualarm_ros.nodes.{n}", "--ros-args", "-p", f"epoch_ns:={epoch}",
                                  "--log-level", "error"], env=ros_env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
             for n in ("plant", "controller", "reference")}
    code = r'''
import json, sys, time, rclpy
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
rclpy.init(); n = Node("diag_probe"); seen = []
def cb(m):
    for st in m.status:
        if st.name == "dualarm/controller":
            seen.append((time.monotonic(), ord(st.level) if isinstance(st.level, bytes) else st.level, st.message,
                         {kv.key: kv.value for kv in st.values}))
n.create_subscription(DiagnosticArray, "/diagnostics", cb, 10)
end = time.monotonic() + float(sys.argv[1])
# a new participant's discovery can wait for the next announcement (~3 s): up to 10 s more
while time.monotonic() < end or (not seen and time.monotonic() < end + 10.0): rclpy.spin_once(n, timeout_sec=0.1)
print(json.dumps(seen[-1] if seen else None))
'''
    try:
        time.sleep(8)  # start-up plus a few seconds of control
        before = subprocess.run([PY, "-c", code, "2.5"], env=ros_env, capture_output=True, text=True, timeout=60)
        procs["plant"].send_signal(signal.SIGKILL)
        procs["plant"].wait(10)
        time.sleep(0.5)
        after = subprocess.run([PY, "-c", code, "3"], env=ros_env, capture_output=True, text=True, timeout=60)
        later = subprocess.run([PY, "-c", code, "2.5"], env=ros_env, capture_output=True, text=True, timeout=60)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    b = json.loads(before.stdout.strip().splitlines()[-1])
    a = json.loads(after.stdout.strip().splitlines()[-1])
    assert b is not None and b[1] == 0 and int(b[3]["commands"]) > 1000, b
    assert a is not None and a[1] == 2, a  # DiagnosticStatus.ERROR
    assert "stale state" in a[2] and "not commanding" in a[2], a
    c = json.loads(later.stdout.strip().splitlines()[-1])
    assert c is not None and c[1] == 2 and int(c[3]["commands"]) == int(a[3]["commands"]), (a, c)  # no new commands
    assert int(c[3]["ticks"]) > int(a[3]["ticks"])  # while its loop keeps running
    assert procs["controller"].returncode in (0, -signal.SIGINT)


def test_recorder_killed_graph_keeps_running_and_bag_is_recoverable(ros_env, tmp_path):
    bag = tmp_path / "bag"
    ra = launch(["--clock", "sim", "--duration", "8", "--record", str(bag), "--output", str(tmp_path / "out")],
                ros_env)
    try:
        rec = child_pid(ra.pid, "dualarm_ros.record")
        lines = read_until(ra, plant_time_reached(1), 120)
        time.sleep(1.5)  # past the first chunk
        alive = Path(f"/proc/{rec}").exists()
        if alive:
            os.kill(rec, signal.SIGKILL)
        out = "".join(lines) + finish(ra, 180)
        assert alive, "the recorder was gone before it was killed:\n" + out[-3000:]
    finally:
        if ra.poll() is None:
            ra.kill()
    assert "the recorder exited with code -9" in out and "the graph keeps running" in out, out[-3000:]
    assert ra.returncode == 1, out[-3000:]  # the run completed, but its recording did not
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["ticks"] >= 7990 and max(summary["mse"]) < 1e-8, out[-3000:]  # it ran to the end
    rep = subprocess.run([PY, "-m", "dualarm_ros.record", "--repair", str(bag)], env=ros_env,
                         capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0, rep.stdout + rep.stderr
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        n = sum(1 for _ in reader.messages())
        assert n > 1000 and n == reader.message_count


def test_rogue_publisher_is_rejected_and_the_loop_keeps_running(ros_env, tmp_path):
    """10 kHz of malformed and out-of-range commands on the command topic: the plant
    rejects and counts them, stays finite, and the real controller keeps the object on
    track. The loop's timing under the flood is printed (targets live in the bench)."""
    ra = launch(["--clock", "wall", "--duration", "10", "--output", str(tmp_path)], ros_env)
    try:
        lines = read_until(ra, plant_time_reached(2), 90)
        rogue = subprocess.run([PY, str(HERE / "rogue.py"), "5", "10000"], env=ros_env, capture_output=True,
                               text=True, timeout=60)
        out = "".join(lines) + finish(ra, 120)
    finally:
        if ra.poll() is None:
            ra.kill()
    assert rogue.returncode == 0, rogue.stderr[-2000:]
    sent = json.loads(rogue.stdout.strip().splitlines()[-1])
    summary = json.loads((tmp_path / "summary.json").read_text())
    plant, ctrl = summary["plant_diagnostics"], summary["controller_diagnostics"]
    print(f"rogue sent {sent['sent']} at {sent['rate_hz']:.0f} Hz; plant rejected {plant['commands_rejected']}; "
          f"controller {ctrl['rate_hz']} Hz, period error p99 {ctrl['period_error_ms_p99']} ms; "
          f"latency p99 {plant['latency_ms_p99']} ms; MSE {summary['mse']}")
    assert ra.returncode == 0, out[-3000:]
    for reason in ("NaN or Inf effort", "effort length differs from name length", "unknown joint name",
                   "effort out of range", "stale stamp"):
        assert int(plant.get(f"rejected: {reason}", 0)) > 0, (reason, plant)
    assert sent["rate_hz"] >= 5000, sent  # a flood, as meant (10 kHz requested)
    assert int(plant["commands_rejected"]) >= 0.5 * sent["sent"]
    # The flood costs CPU the loop needs (on two cores: the rogue, the plant rejecting, the
    # controller), so tracking degrades while it lasts; the graph must stay finite, alive
    # and commanding. The figures under the flood are printed above and in the bench notes.
    assert all(math.isfinite(v) for v in summary["mse"]) and max(summary["mse"]) < 0.05, summary["mse"]
    assert plant["mode"] == "command"
