"""The viz node's 3D scene, recorded and checked against the states it draws.

run_all starts the viz node by default (in the composed graph's process on the sim clock,
as a process of its own on the wall clock); the recorder records ``/viz/markers``. Every
recorded scene must be the scenario's geometry at one recorded state: the object box where
``/object/state`` has the object, each link as long as the scenario says, each arm's end
effector on its grasp point, to 1 mm; x_d at the reference's knot of the scene's stamp and
each F_Id arrow the internal force in force then, as the reference node streamed them.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

from dualarm_sim.recordings import raw_messages
from dualarm_sim.params.scenario import load_scenario
from dualarm_sim.drawing.scene import FORCE_SCALE_M_PER_N

pytestmark = pytest.mark.ros
PY = sys.executable
MM = 1e-3


def _stamp(h) -> int:
    return h.stamp.sec * 10**9 + h.stamp.nanosec


def _record(env, tmp_path: Path, *args) -> Path:
    bag = tmp_path / "bag"
    out = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--record", str(bag), "--output", str(tmp_path / "run"),
                          *args], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return bag


def _decoded(bag: Path):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from geometry_msgs.msg import WrenchStamped
    from visualization_msgs.msg import MarkerArray

    types = {"/viz/markers": MarkerArray, "/object/state": Odometry, "/joint_states": JointState,
             "/joint_states_throttle": JointState}
    types.update({f"/arm{i}/wrench{s}": WrenchStamped for i in (1, 2, 3) for s in ("", "_throttle")})
    from trajectory_msgs.msg import JointTrajectory

    types.update({"/reference/trajectory": JointTrajectory, "/reference/internal_force": JointTrajectory})
    out = {t: [] for t in types}
    for topic, _ty, _log, _pub, _seq, data in raw_messages(bag, topics=list(types)):
        out[topic].append(deserialize_message(data, types[topic]))
    return out


def _check_scenes(msgs, sc, wall: bool = False):
    """Every scene is the recorded state it is stamped with. On the sim clock each is drawn
    once its reference is in, so each has x_d, F_Id and the path; on the wall clock the viz
    draws the newest state at once, and on a loaded machine the reference windows (x_d,
    F_Id) of its time may not have arrived yet: their markers may then be missing, not wrong."""
    odom = {_stamp(m.header): (m.pose.pose.position.x, m.pose.pose.position.y) for m in msgs["/object/state"]}
    joints = {_stamp(m.header): list(m.position) for m in msgs["/joint_states"]}
    scenes = msgs["/viz/markers"]
    assert scenes, "no /viz/markers recorded"
    # The reference as the reference node streamed it: x_d at each knot's stamp (header: the
    # epoch; time_from_start: plant time), F_Id in force from each point's stamp on.
    x_d, F_Id = {}, []
    for topic, into in (("/reference/trajectory", x_d), ("/reference/internal_force", F_Id)):
        assert msgs[topic], f"no {topic} recorded"
        for w in msgs[topic]:
            for pt in w.points:
                at = _stamp(w.header) + pt.time_from_start.sec * 10**9 + pt.time_from_start.nanosec
                if into is x_d:
                    x_d[at] = tuple(pt.positions[:2])
                else:
                    F_Id.append((at, np.reshape(pt.effort, (sc.k, 2))))
    F_Id.sort(key=lambda step: step[0])
    checked = with_reference = with_force = 0
    for arr in scenes:
        by = {(m.ns, m.id): m for m in arr.markers}
        stamp = _stamp(arr.markers[0].header)
        assert {_stamp(m.header) for m in arr.markers} == {stamp} and {m.header.frame_id for m in arr.markers} == {"world"}
        if stamp not in odom or stamp not in joints:
            continue  # a state the recorder lost (the wall clock's keep-last streams on a loaded machine)
        checked += 1
        obj = by[("object", 0)].pose.position
        assert np.hypot(obj.x - odom[stamp][0], obj.y - odom[stamp][1]) < MM
        grasps = [(p.x, p.y) for p in by[("grasps", 0)].points]
        for i, arm in enumerate(sc.arms):
            base, elbow, tip = [(p.x, p.y) for p in by[("links", i)].points]
            assert np.allclose(base, arm.base, atol=MM)
            assert abs(np.hypot(*np.subtract(elbow, base)) - arm.link_lengths[0]) < MM
            assert abs(np.hypot(*np.subtract(tip, elbow)) - arm.link_lengths[1]) < MM
            assert np.hypot(*np.subtract(tip, grasps[i])) < MM  # a rigid grasp
            assert np.hypot(tip[0] - arm.grasp_offset[0] - odom[stamp][0], tip[1] - arm.grasp_offset[1] - odom[stamp][1]) < MM
            # the joint angles drawn are the recorded ones: q1 is the first link's direction
            q1 = joints[stamp][2 * i]
            assert np.allclose(np.subtract(elbow, base), arm.link_lengths[0] * np.array([np.cos(q1), np.sin(q1)]),
                               atol=MM)
            assert ("force", i) in by
            assert ("F_Id", i) in by or wall, f"a sim-clock scene without F_Id at {stamp}"
            if ("F_Id", i) in by:  # the arrow from the grasp: the F_Id in force at the stamp, 0.02 m per N
                in_force = [f for at, f in F_Id if at <= stamp]
                assert in_force, f"F_Id drawn at {stamp}, before the reference's first point"
                a, b = by[("F_Id", i)].points
                assert np.allclose([a.x, a.y], grasps[i], atol=1e-12)
                assert np.allclose([(b.x - a.x) / FORCE_SCALE_M_PER_N, (b.y - a.y) / FORCE_SCALE_M_PER_N],
                                   in_force[-1][i], atol=1e-9), (stamp, i, in_force[-1][i])
                with_force += 1
        if ("x_d", 0) in by:
            with_reference += 1
            assert stamp in x_d, f"x_d drawn at {stamp}, a tick the reference never streamed"
            drawn = by[("x_d", 0)].pose.position
            assert np.allclose([drawn.x, drawn.y], x_d[stamp], atol=1e-12), (stamp, drawn, x_d[stamp])
            assert len(by[("reference path", 0)].points) > 10
        else:
            assert wall, f"a sim-clock scene without its reference at {stamp}"
    assert checked >= 0.9 * len(scenes), f"only {checked} of {len(scenes)} scenes are of a recorded state"
    assert with_reference >= 1 and with_force >= sc.k, "no scene with the reference drawn"
    return sorted(_stamp(a.markers[0].header) for a in scenes)


def test_sim_clock_scene_is_the_recorded_states_at_30_hz(ros_env, tmp_path):
    sc = load_scenario("paper")
    bag = _record(ros_env, tmp_path, "--clock", "sim", "--duration", "3")
    msgs = _decoded(bag)
    # the lockstep waits for the recorder on each writer: every state from tick 0 is in the bag
    js = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs["/joint_states"]]
    assert js == [k * 1_000_000 for k in range(3001)], (len(js), js[:3])
    stamps = _check_scenes(msgs, sc)
    # 30 Hz of plant time: one scene per 33 ms of stamps (the lockstep sends every state), t = 0 to 3 s
    gaps = np.diff(stamps)
    assert set(gaps.tolist()) == {33_000_000}, sorted(set(gaps.tolist()))
    assert 85 <= len(stamps) <= 92
    # F_Id drawn as the scenario's: arm 1 (5, 5) N, 0.02 m per N
    f = next(m for m in msgs["/viz/markers"][-1].markers if (m.ns, m.id) == ("F_Id", 0))
    assert np.allclose([f.points[1].x - f.points[0].x, f.points[1].y - f.points[0].y], [0.1, 0.1], atol=1e-9)

    # the same run as an animation, from the bag (analyze --animate): one frame per 0.1 s
    out = subprocess.run([PY, "-m", "dualarm_ros.analyze", str(bag), "-o", str(tmp_path / "an"), "--no-csv",
                          "--no-figures", "--animate"], env=ros_env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "analyze: animation " in out.stdout and "30 frames" in out.stdout, out.stdout
    from PIL import Image

    assert Image.open(tmp_path / "an" / "run.gif").n_frames == 30


@pytest.mark.wall
def test_wall_clock_three_arms_scene_in_its_own_process(ros_env, tmp_path):
    sc = load_scenario("three_arms")
    msgs = _decoded(_record(ros_env, tmp_path, "--clock", "wall", "--duration", "3", "--scenario", "three_arms"))
    stamps = _check_scenes(msgs, sc, wall=True)
    assert max(len(a.markers) for a in msgs["/viz/markers"]) == 4 + 3 * sc.k + 2  # bases, joints, object, grasps; per arm a link, a force, F_Id; path, x_d
    assert len(stamps) >= 30  # a loaded machine may drop a few; 3 s of plant time at 30 Hz is 90
    # The viz reads the plant's throttled streams: every 33rd state and wrench sample, the
    # same messages as on the 1 kHz topics.
    every_ns = round(1.0 / (sc.graph.throttle_rate * sc.sim.dt)) * round(sc.sim.dt * 1e9)
    for topic in ["/joint_states", *[f"/arm{i + 1}/wrench" for i in range(sc.k)]]:
        full = {_stamp(m.header): m for m in msgs[topic]}
        throttled = msgs[topic.replace("states", "states_throttle") if "joint" in topic else topic + "_throttle"]
        assert len(throttled) >= 30, topic
        stamps_t = [_stamp(m.header) for m in throttled]
        assert all(b > a and (b - a) % every_ns == 0 for a, b in zip(stamps_t, stamps_t[1:])), topic
        same = [m == full[_stamp(m.header)] for m in throttled if _stamp(m.header) in full]
        assert len(same) >= 0.9 * len(throttled) and all(same), topic


def test_no_viz_leaves_the_scene_out(ros_env, tmp_path):
    bag = _record(ros_env, tmp_path, "--clock", "sim", "--duration", "1", "--no-viz")
    assert not list(raw_messages(bag, topics=["/viz/markers"]))
