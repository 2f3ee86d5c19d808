"""The live ROS 2 graph: real node processes over DDS, each test on its own ROS_DOMAIN_ID
with loopback-only discovery (fixture ``ros_env``)."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_sim.params.scenario import load_scenario
from dualarm_sim.simulation.simulator import simulate
from graph_wait import Observer, children, child_pid, run_all, steps, wait_until

pytestmark = pytest.mark.ros
PY = sys.executable


#: The internal-force error RMS of the offline simulation of the paper scenario is about
#: 0.008 N (30 s); the graph on the sim clock equals it, and on the wall clock so do the
#: ticks whose command arrived in time (measured 0.008-0.011 N in nine 30 s runs, some loaded).
OFFLINE_INTERNAL_FORCE_RMS_N = 0.1


def start(args, env, log: Path):
    """A node process, its output to ``log`` (a pipe nobody reads would block it once full)."""
    with open(log, "w") as f:
        return subprocess.Popen([PY, *args], env=env, stdout=f, stderr=subprocess.STDOUT)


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


def plant_commanded(obs, after_steps, what="the plant stepping under the controller's commands", since=0.0):
    """The first plant status past ``after_steps`` steps in command mode (the loop is closed)."""
    return obs.wait("dualarm/plant", lambda s: steps(s) > after_steps and s["values"].get("mode") == "command",
                    what, since=since)


def finite_positions(obs) -> bool:
    """Every object position the plant reported is finite (and there was at least one)."""
    xs = [(float(s["values"]["object_x_m"]), float(s["values"]["object_y_m"])) for s in obs.since("dualarm/plant")
          if "object_x_m" in s["values"]]
    return bool(xs) and all(math.isfinite(v) for p in xs for v in p)


def node_args(name, epoch_ns, *extra):
    return ["-m", f"dualarm_ros.nodes.{name}", "--ros-args", "-p", f"epoch_ns:={epoch_ns}",
            "--log-level", "warn", *extra]


def lockstep_args(name, *extra):
    """A node on the sim clock (the plant publishes /clock and waits for each command)."""
    sim = [] if name == "plant" else ["-p", "use_sim_time:=true"]
    return ["-m", f"dualarm_ros.nodes.{name}", "--ros-args", "-p", "lockstep:=true", "-p", "sim.duration:=600.0",
            *sim, "--log-level", "warn", *extra]


def test_in_time_ticks_exclude_late_and_held_periods_and_the_one_after():
    """The wall-clock summary's split: a tick counts as commanded in time unless its period,
    or the one before, ran on a late (held) command or in the safe hold; e_FI of tick k is
    the wrench sample at the start of period k (collect's alignment). A paper instant
    within HOLD_RECOVERY_S after a hold is left out of the in-time MSE."""
    from dualarm_ros.launch.monitor import HOLD_RECOVERY_S, command_timing, in_time_mask
    from dualarm_sim.analysis.run_arrays import RunArrays

    def run(ticks, e_FI, e):
        return RunArrays(ticks=ticks, t=ticks * 1e-3, e=e, e_FI=e_FI, tau=np.zeros((ticks.size, 2, 2)))

    ticks = np.arange(1000, 1010)
    ok = in_time_mask(ticks, late_ticks=[1002, 1003], hold_ticks=[1007])
    assert ok.tolist() == [True, True, False, False, False, True, True, False, False, True]
    e_FI = np.where(ok, 0.01, 3.0)[:, None] * np.ones((1, 4))
    e = np.zeros((ticks.size, 2))
    got = command_timing(run(ticks, e_FI, e),
                         {"late_command_ticks": np.array([1002, 1003]), "hold_ticks": np.array([1007])}, 1e-3)
    assert got["late_command_ticks"] == 2 and got["hold_ticks"] == 1
    assert got["in_time_ticks"] == 5 and got["late_affected_ticks"] == 5
    assert got["internal_force_error_in_time_rms_N"] == pytest.approx(0.01)
    assert got["internal_force_error_late_max_N"] == pytest.approx(3.0)
    # before t0 = 1 s nothing counts; an empty timing file (nothing late) leaves all in time
    got = command_timing(run(ticks - 500, e_FI, e),
                         {"late_command_ticks": np.array([]), "hold_ticks": np.array([])}, 1e-3)
    assert got["in_time_ticks"] == 0 and np.isnan(got["internal_force_error_in_time_rms_N"])
    # 10 s: instants 1, 4 and 7 s; a hold at 2.5 s spoils the one at 4 s only
    ticks = np.arange(0, 10000)
    e = np.full((ticks.size, 2), 1e-5)
    e[3000:4500] = 1e-3
    arrays = run(ticks, np.zeros((ticks.size, 4)), e)
    got = command_timing(arrays, {"late_command_ticks": [], "hold_ticks": np.arange(2500, 2520)}, 1e-3)
    assert 4.0 - HOLD_RECOVERY_S <= 2.5 and got["mse_instants_after_hold"] == [4.0]
    assert got["mse_instants_in_time"] == 2 and got["mse_in_time"] == pytest.approx([1e-10, 1e-10])


@pytest.mark.parametrize("engine, duration", [("analytic", 10), ("mujoco", 2)])
def test_sim_clock_graph_matches_offline_simulation(ros_env, tmp_path, engine, duration):
    """Lockstep, the paper scenario on each engine (``plant.engine``): object position equal
    to dualarm_sim's offline run on the same engine to 1e-9 m at every step (MuJoCo: 2 s,
    measured 0.0 m; it would be 4e-9 m if the offline loop fed the controller the object's
    own state instead of the encoders' view of it, which the node has)."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    out = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", str(duration),
                          "--set", f"plant.engine={engine}", "--output", str(tmp_path)], env=ros_env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    run = np.load(tmp_path / "run.npz")
    offline = simulate(load_scenario("paper").with_overrides({"sim.duration": float(duration),
                                                              "plant.engine": engine}))
    n = duration * 1000
    ticks = run["x_all_ticks"]
    missing = sorted(set(range(n)) - set(ticks.tolist()))
    assert np.array_equal(ticks[:n], np.arange(n)), (  # every step seen, none missing
        f"{len(missing)} steps missing, first {missing[:5]}, last {missing[-5:]}")
    err = np.abs(run["x_all"][:n] - offline.x).max()
    assert err <= 1e-9, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["internal_force_error_rms_N"] < OFFLINE_INTERNAL_FORCE_RMS_N
    assert max(summary["mse"]) < 1e-8
    # the grasps' violation is a figure of the live run too, the offline run's (0 on rigid grasps)
    plant = summary["plant_diagnostics"]
    violation = offline.plant_figures["constraint_violation_max_m"] if offline.plant_figures else 0.0
    assert plant["engine"] == engine and (violation > 0.0) == (engine == "mujoco")
    assert float(plant["constraint_violation_max_m"]) == pytest.approx(violation, rel=0.02)


def test_topics_have_standard_types_and_flow(ros_env, tmp_path):
    """Every topic with its standard type, and the 1 kHz streams flowing (sim clock)."""
    expected = {"/joint_states": "sensor_msgs/msg/JointState", "/arm1/wrench": "geometry_msgs/msg/WrenchStamped",
                "/arm2/wrench": "geometry_msgs/msg/WrenchStamped", "/object/state": "nav_msgs/msg/Odometry",
                "/joint_commands": "sensor_msgs/msg/JointState",
                "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
                "/controller/state": "sensor_msgs/msg/JointState",
                "/reference/trajectory": "trajectory_msgs/msg/JointTrajectory",
                "/reference/internal_force": "trajectory_msgs/msg/JointTrajectory",
                "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray", "/clock": "rosgraph_msgs/msg/Clock"}
    obs = Observer(ros_env, "--rates")
    # /effort_controller/commands is opt-in (graph.publish_multiarray): switched on here.
    opt_in = {"controller": ("-p", "graph.publish_multiarray:=true")}
    procs = {n: start(lockstep_args(n, *opt_in.get(n, ())), ros_env, tmp_path / f"{n}.log")
             for n in ("plant", "controller", "reference")}
    try:
        plant_commanded(obs, 100)
        # Discovery of every topic, then the streams counted from there.
        graph = obs.wait("_graph", lambda g: set(expected) <= set(g["types"]), "every topic discovered by the probe")
        types = graph["types"]
        for topic, typ in expected.items():
            assert types.get(topic) == [typ], (topic, types.get(topic))
        # both 1 kHz streams flow to an outside subscriber ...
        obs.wait("_graph", lambda g: g["counts"]["/joint_states"] > 100 and g["counts"]["/joint_commands"] > 100,
                 "100 messages each on /joint_states and /joint_commands at the probe")
        # ... and, lockstep, the plant made exactly one step per accepted command
        plant = plant_commanded(obs, 100, since=time.monotonic())
    finally:
        obs.stop()
        stop(*procs.values())
    assert 0 <= steps(plant) - int(plant["values"]["commands_accepted"]) <= 1, plant


@pytest.mark.wall
def test_wall_clock_30s_run_tracks(ros_env, tmp_path):
    """A 30 s real-time run at 1 kHz of the default graph, judged on the whole run
    (``tests/live_judge.py``): no safe hold, no late command, every tick commanded, |e|^2
    <= 1e-8 at every paper instant, the internal-force error under 1 N, and equal to the
    offline simulation tick for tick (the composed graph hands states and commands over
    in-process). How fast each tick ran is the bench's (``dualarm_ros.bench``)."""
    from live_judge import describe, problems

    out = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", "30", "--no-figures",
                          "--output", str(tmp_path / "out")], env=ros_env, capture_output=True, text=True, timeout=300)
    print(out.stdout[-2500:])
    print(describe(tmp_path / "out"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    bad = problems(tmp_path / "out")
    assert not bad, "; ".join(bad)


def test_watchdog_holds_when_controller_is_killed(ros_env, tmp_path):
    """Sim clock: once the controller is gone the plant steps on its own after
    graph.lockstep_timeout, the watchdog engages the safe hold, and the object stays put."""
    obs = Observer(ros_env)
    procs = {n: start(lockstep_args(n), ros_env, tmp_path / f"{n}.log") for n in ("plant", "controller", "reference")}
    try:
        plant_commanded(obs, 1000)
        procs["controller"].send_signal(signal.SIGKILL)
        procs["controller"].wait(10)
        killed = time.monotonic()
        # The hold comes about 1 s after the kill (graph.lockstep_timeout, then 10 periods);
        # it must last, with the object where it was: a status 2 s into it.
        first = obs.wait("dualarm/plant", lambda s: s["values"]["mode"] == "hold",
                         "the safe hold after the controller was killed", since=killed)
        plant = obs.wait("dualarm/plant", lambda s: True, "a plant status 2 s into the hold",
                         since=first["t"] + 2.0)["values"]
    finally:
        obs.stop()
        stop(*procs.values())
    timeline = [(round(s["t"] - killed, 3), s["values"]["mode"], s["values"]["steps"])
                for s in obs.since("dualarm/plant", killed - 3.0)]
    assert plant["mode"] == "hold" and int(plant["watchdog_engagements"]) == 1, \
        json.dumps({"last": plant, "timeline (s after the kill, mode, steps)": timeline})
    assert finite_positions(obs)
    # The object stays near where the hold began (gravity compensation plus damping), by the
    # plant's own account. (Comparing with an earlier reading was ill-posed: the object
    # tracks the 0.3 m cosine until the kill, up to 0.3 m/s.)
    assert float(plant["hold_moved_mm"]) < 30.0, plant


FOLLOW = {"plant": ["-p", "follow.controller:=/controller"],
          "controller": ["-p", "follow.plant:=/plant", "-p", "follow.reference:=/reference"], "reference": []}


@pytest.mark.wall
def test_bad_messages_from_strangers_are_rejected_and_counted(ros_env, tmp_path):
    """The probe publishes malformed and out-of-range commands and non-finite joint states
    while plant, controller and reference run as run_all starts them (each following the
    others by name). The plant and the controller reject every one of the probe's messages
    as not from the source they follow, before looking at its contents (those checks are
    fuzzed on the nodes' callbacks in test_fuzz_nodes.py), and the loop keeps running."""
    obs = Observer(ros_env, "--publish-bad")
    procs = {n: start(lockstep_args(n, *FOLLOW[n]), ros_env, tmp_path / f"{n}.log")
             for n in ("plant", "controller", "reference")}
    try:
        plant_commanded(obs, 100)
        # A stranger is named by its writer's GID until discovery has told which node it is:
        # wait for the report that names it.
        plant = obs.wait("dualarm/plant", lambda s: int(s["values"].get(
            "rejected: from a controller other than the one followed", 0)) > 0
            and "/graph_probe" in s["values"].get("other sources: controller", ""),
            "the plant rejecting the probe's commands and naming it")["values"]
        ctrl = obs.wait("dualarm/controller", lambda s: int(s["values"].get(
            "rejected: from a plant other than the one followed", 0)) > 0
            and "/graph_probe" in s["values"].get("other sources: plant", ""),
            "the controller rejecting the probe's joint states and naming it")["values"]
        last = plant_commanded(obs, 0, "the plant still commanded after the bad messages", since=time.monotonic())
        # The source the plant follows in the end: /controller (the status the first
        # rejection came in may be from the moments the probe was followed on trust).
        final = obs.wait("dualarm/plant", lambda s: s["values"].get("source: controller", "").startswith("/controller "),
                         "the plant following /controller", since=time.monotonic())["values"]
    finally:
        obs.stop()
        stop(*procs.values())
    sent = obs.latest("_graph")["bad_sent"]
    assert sent > 0
    # Rejected as a stranger, before any check of its contents, except while it was followed
    # on trust: heard first, before the graph had named it (sources.py); then the plant said
    # it let the probe go.
    content = int(plant["commands_rejected"]) - int(plant["rejected: from a controller other than the one followed"])
    if content:
        log = (tmp_path / "plant.log").read_text()
        assert "/graph_probe" in log and "not /controller: no longer followed" in log, (plant, log[-2000:])
    assert "/graph_probe" in plant["other sources: controller"], plant
    assert "/graph_probe" in final["other sources: controller"], final
    assert "/graph_probe" in ctrl["other sources: plant"], ctrl
    assert finite_positions(obs) and last["values"]["mode"] == "command"
    for p in procs.values():
        assert p.poll() is None or p.returncode == 0


def test_ctrl_c_leaves_no_orphans(ros_env):
    ra = run_all(["--clock", "wall", "--duration", "60"], ros_env, start_new_session=True)
    try:
        ra.wait_plant_time(1.0)  # the graph is up and running
        kids = wait_until(lambda: len(children(ra.pid)) >= 2, "the launcher's two children (graph, viz)") and children(ra.pid)
        os.killpg(ra.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        out = ra.finish(120)
    finally:
        ra.kill()
    assert ra.returncode == 130, out[-2000:]

    def alive():
        running = []
        for pid in kids:
            try:
                if "zombie" not in Path(f"/proc/{pid}/status").read_text():
                    running.append(pid)
            except FileNotFoundError:  # gone
                pass
        return running

    wait_until(lambda: not alive(), "every child gone", timeout=30, detail=lambda: f"still running: {alive()}")


def test_launcher_names_a_child_that_dies(ros_env):
    ra = run_all(["--clock", "wall", "--no-compose", "--duration", "60"], ros_env)
    try:
        ra.wait_plant_time(1.0)  # the graph is up and running
        os.kill(child_pid(ra.pid, "dualarm_ros.nodes.controller"), signal.SIGKILL)
        out = ra.finish(120)
    finally:
        ra.kill()
    assert ra.returncode != 0
    assert "child 'controller' exited with code -9" in out, out[-3000:]


def test_unreachable_reference_is_refused(ros_env):
    out = subprocess.run([PY, "-m", "dualarm_ros.nodes.reference", "--ros-args", "-p", "reference.center:=[1.8, 0.8]"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "trajectory refused: reference at t = 0.000 s" in out.stderr and "cannot reach point" in out.stderr


def test_runtime_gain_changes_are_validated(ros_env, tmp_path):
    epoch = time.time_ns() + int(60e9)  # idle graph: only the parameter service matters
    ctrl = start(node_args("controller", epoch), ros_env, tmp_path / "controller.log")
    code = r'''
import json, sys, rclpy
from rclpy.node import Node
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
rclpy.init(); n = Node("setter")
cli = n.create_client(SetParameters, "/controller/set_parameters")
assert cli.wait_for_service(timeout_sec=120), "the controller's parameter service never appeared"
def call(name, value):
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    fut = cli.call_async(req); rclpy.spin_until_future_complete(n, fut, timeout_sec=60)
    assert fut.done(), f"no answer to setting {name} = {value!r} within 60 s"
    r = fut.result().results[0]
    return [r.successful, r.reason]
out = [call("controller.K_I", v) for v in (0.5, -2.0, 1e12)] + [call("controller.switching", "tanh")]
print(json.dumps(out))
'''
    try:
        res = subprocess.run([PY, "-c", code], env=ros_env, capture_output=True, text=True, timeout=300)
    finally:
        stop(ctrl)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out[0][0] is True
    assert out[1][0] is False and "K_I" in out[1][1] and "-2.0" in out[1][1]
    # an absurd gain: refused by the descriptor's range (rclpy's wording names all three)
    assert out[2][0] is False and "controller.K_I" in out[2][1] and "100" in out[2][1] \
        and "1000000000000" in out[2][1], out[2]
    assert out[3][0] is False and "controller.switching = 'tanh' is not allowed" in out[3][1]


def test_progress_line_takes_the_internal_force_error_by_name():
    """/controller/state carries torques and the load estimate after e_FI: the progress
    line's max|e_FI| must be the largest e_FI entry, not a torque."""
    from types import SimpleNamespace

    from dualarm_ros.launch.summary import progress_line

    names = ["e_x", "e_y", "s_x", "s_y", "F_hat_x", "F_hat_y", "tau_a_x", "tau_a_y", "x_d", "y_d",
             "e_FI_arm1_fx", "e_FI_arm1_fy", "e_FI_arm2_fx", "e_FI_arm2_fy",
             "tau_arm1_joint1", "tau_arm1_joint2", "tau_arm2_joint1", "tau_arm2_joint2", "load_hat_x", "load_hat_y"]
    values = [1e-5, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0.007, -0.009, 0.002, 0.001, 15.0, 3.0, -4.0, 2.0, 0.1, 0.2]
    state = SimpleNamespace(name=names, position=values)
    line = progress_line(SimpleNamespace(latest=lambda key: state, diag={}), 1.0, 2.0)
    assert "max|e_FI| = 9.000e-03 N" in line, line
