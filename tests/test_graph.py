"""The live ROS 2 graph: real node processes over DDS, each test on its own ROS_DOMAIN_ID
with loopback-only discovery (fixture ``ros_env``)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_sim.params import load_scenario
from dualarm_sim.simulate import simulate

pytestmark = pytest.mark.ros
HERE = Path(__file__).parent
PY = sys.executable


def start(args, env, **kw):
    return subprocess.Popen([PY, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, **kw)


def stop(*procs, sig=signal.SIGINT):
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def probe(env, seconds, *extra):
    out = subprocess.run([PY, str(HERE / "graph_probe.py"), str(seconds), *extra], env=env,
                         capture_output=True, text=True, timeout=seconds + 60)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def node_args(name, epoch_ns, *extra):
    return ["-m", f"dualarm_ros.nodes.{name}", "--ros-args", "-p", f"epoch_ns:={epoch_ns}",
            "--log-level", "warn", *extra]


def lockstep_args(name, *extra):
    """A node on the sim clock (the plant publishes /clock and waits for each command)."""
    sim = [] if name == "plant" else ["-p", "use_sim_time:=true"]
    return ["-m", f"dualarm_ros.nodes.{name}", "--ros-args", "-p", "lockstep:=true", "-p", "sim.duration:=600.0",
            *sim, "--log-level", "warn", *extra]


def test_sim_clock_graph_matches_offline_simulation(ros_env, tmp_path):
    """Lockstep, 10 s of the paper scenario: object position equal to dualarm_sim's to 1e-9 m
    at every step."""
    out = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", "10",
                          "--output", str(tmp_path)], env=ros_env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    run = np.load(tmp_path / "run.npz")
    offline = simulate(load_scenario("paper").with_overrides({"sim.duration": 10.0}))
    ticks = run["x_all_ticks"]
    missing = sorted(set(range(10000)) - set(ticks.tolist()))
    assert np.array_equal(ticks[:10000], np.arange(10000)), (  # every step seen, none missing
        f"{len(missing)} steps missing, first {missing[:5]}, last {missing[-5:]}")
    err = np.abs(run["x_all"][:10000] - offline.x).max()
    assert err <= 1e-9, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["internal_force_error_rms_N"] < 0.1
    assert max(summary["mse"]) < 1e-8


def test_topics_have_standard_types_and_flow(ros_env):
    """Every topic with its standard type, and the 1 kHz streams flowing (sim clock)."""
    procs = {n: start(lockstep_args(n), ros_env) for n in ("plant", "controller", "reference")}
    try:
        time.sleep(5)
        seen = probe(ros_env, 4, "--rates")
    finally:
        stop(*procs.values())
    types = seen["types"]
    expected = {"/joint_states": "sensor_msgs/msg/JointState", "/arm1/wrench": "geometry_msgs/msg/WrenchStamped",
                "/arm2/wrench": "geometry_msgs/msg/WrenchStamped", "/object/state": "nav_msgs/msg/Odometry",
                "/joint_commands": "sensor_msgs/msg/JointState",
                "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
                "/controller/state": "sensor_msgs/msg/JointState",
                "/reference/trajectory": "trajectory_msgs/msg/JointTrajectory",
                "/reference/internal_force": "trajectory_msgs/msg/JointTrajectory",
                "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray", "/clock": "rosgraph_msgs/msg/Clock"}
    for topic, typ in expected.items():
        assert types.get(topic) == [typ], (topic, types.get(topic))
    # both 1 kHz streams flow to an outside subscriber ...
    assert seen["counts"]["/joint_states"] > 100 and seen["counts"]["/joint_commands"] > 100
    # ... and, lockstep, the plant made exactly one step per accepted command
    plant = seen["diagnostics"]["dualarm/plant"]
    assert int(plant["steps"]) > 100
    assert 0 <= int(plant["steps"]) - int(plant["commands_accepted"]) <= 1


def test_wall_clock_30s_run_tracks(ros_env, tmp_path):
    """A 30 s real-time run at 1 kHz tracks with MSE <= 1e-8 per axis, without divergence.
    (Loop timing is printed; its targets live in dualarm_ros.bench.)"""
    out = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", "30",
                          "--output", str(tmp_path)], env=ros_env, capture_output=True, text=True, timeout=300)
    print(out.stdout[-1800:])
    assert out.returncode == 0, out.stdout[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["ticks"] > 28000
    assert max(summary["mse"]) <= 1e-8, summary["mse"]
    # A command that misses its period leaves the previous one held for another period,
    # which shows as a short internal-force spike (the offline target, 0.1 N RMS, assumes
    # none are late); the bench reports how many were late.
    assert summary["internal_force_error_rms_N"] < 1.0
    assert int(summary["plant_diagnostics"]["watchdog_engagements"]) <= 20


def test_watchdog_holds_when_controller_is_killed(ros_env):
    """Sim clock: once the controller is gone the plant steps on its own after
    graph.lockstep_timeout, the watchdog engages the safe hold, and the object stays put."""
    procs = {n: start(lockstep_args(n), ros_env) for n in ("plant", "controller", "reference")}
    try:
        time.sleep(6)
        before = probe(ros_env, 2.5)
        assert before["diagnostics"]["dualarm/plant"]["mode"] == "command"
        procs["controller"].send_signal(signal.SIGKILL)
        procs["controller"].wait(10)
        # The hold must come (it does about 1 s after the kill: graph.lockstep_timeout, then
        # 10 periods); the probe listens until it does, up to 14 s, and keeps the timeline.
        after = probe(ros_env, 4, "--until-hold")
    finally:
        stop(*procs.values())
    plant = after["diagnostics"]["dualarm/plant"]
    assert plant["mode"] == "hold" and int(plant["watchdog_engagements"]) == 1, \
        json.dumps({"last": plant, "timeline": after["plant_timeline"]})
    assert after["finite"]
    # The object stays near where the hold began (gravity compensation plus damping), by the
    # plant's own account. (Comparing with the probe's earlier reading was ill-posed: the
    # object tracks the 0.3 m cosine until the kill, up to 0.3 m/s.)
    assert float(plant["hold_moved_mm"]) < 30.0, plant


def test_bad_messages_are_rejected_and_counted(ros_env):
    procs = {n: start(lockstep_args(n), ros_env) for n in ("plant", "controller", "reference")}
    try:
        time.sleep(5)
        seen = probe(ros_env, 4, "--publish-bad")
    finally:
        stop(*procs.values())
    plant = seen["diagnostics"]["dualarm/plant"]
    ctrl = seen["diagnostics"]["dualarm/controller"]
    assert seen["bad_sent"] == 40
    for reason in ("NaN or Inf effort", "effort length differs from name length", "unknown joint name",
                   "effort out of range", "stale stamp"):
        assert int(plant.get(f"rejected: {reason}", 0)) > 0, (reason, plant)
    assert int(ctrl.get("rejected: NaN or Inf in joint_states", 0)) > 0, ctrl
    assert seen["finite"] and plant["mode"] == "command"
    for p in procs.values():
        assert p.poll() is None or p.returncode == 0


def test_ctrl_c_leaves_no_orphans(ros_env):
    ra = start(["-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", "60"], ros_env,
               start_new_session=True)
    time.sleep(6)
    children = subprocess.run(["pgrep", "-P", str(ra.pid)], capture_output=True, text=True).stdout.split()
    assert len(children) >= 3
    os.killpg(ra.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    out, _ = ra.communicate(timeout=60)
    assert ra.returncode == 130, out[-2000:]
    time.sleep(0.5)
    for pid in children:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()


def children_of(pid, pattern, timeout=20.0):
    """PIDs of the children of ``pid`` whose command line matches, waiting until one exists."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kids = subprocess.run(["pgrep", "-P", str(pid), "-f", pattern], capture_output=True,
                              text=True).stdout.split()
        if kids:
            return kids
        time.sleep(0.5)
    return []


def test_launcher_names_a_child_that_dies(ros_env):
    ra = start(["-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", "60"], ros_env)
    try:
        kids = children_of(ra.pid, "dualarm_ros.nodes.controller")
        assert kids
        time.sleep(3)
        os.kill(int(kids[0]), signal.SIGKILL)
        out, _ = ra.communicate(timeout=60)
    finally:
        stop(ra)
    assert ra.returncode != 0
    assert "child 'controller' exited with code -9" in out


def test_unreachable_reference_is_refused(ros_env):
    out = subprocess.run([PY, "-m", "dualarm_ros.nodes.reference", "--ros-args", "-p", "reference.center:=[1.8, 0.8]"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "trajectory refused: reference at t = 0.000 s" in out.stderr and "cannot reach point" in out.stderr


def test_runtime_gain_changes_are_validated(ros_env):
    epoch = time.time_ns() + int(60e9)  # idle graph: only the parameter service matters
    ctrl = start(node_args("controller", epoch), ros_env)
    code = r'''
import sys, time, rclpy
from rclpy.node import Node
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
rclpy.init(); n = Node("setter")
cli = n.create_client(SetParameters, "/controller/set_parameters")
assert cli.wait_for_service(timeout_sec=30)
out = []
for value in (0.5, -2.0, 1e12):
    req = SetParameters.Request(parameters=[Parameter("controller.K_I", value=value).to_parameter_msg()])
    fut = cli.call_async(req); rclpy.spin_until_future_complete(n, fut, timeout_sec=10)
    r = fut.result().results[0]; out.append((r.successful, r.reason))
req = SetParameters.Request(parameters=[Parameter("controller.switching", value="tanh").to_parameter_msg()])
fut = cli.call_async(req); rclpy.spin_until_future_complete(n, fut, timeout_sec=10)
r = fut.result().results[0]; out.append((r.successful, r.reason))
print(out)
'''
    try:
        res = subprocess.run([PY, "-c", code], env=ros_env, capture_output=True, text=True, timeout=90)
    finally:
        stop(ctrl)
    assert res.returncode == 0, res.stderr[-2000:]
    out = eval(res.stdout.strip().splitlines()[-1])
    assert out[0][0] is True
    assert out[1][0] is False and "K_I" in out[1][1] and "-2.0" in out[1][1]
    # an absurd gain: refused by the descriptor's range (rclpy's wording names all three)
    assert out[2][0] is False and "controller.K_I" in out[2][1] and "100" in out[2][1] \
        and "1000000000000" in out[2][1], out[2]
    assert out[3][0] is False and "controller.switching = 'tanh' is not allowed" in out[3][1]
