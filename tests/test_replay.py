"""Replaying a recording through the library's controller (``python -m dualarm_sim.replay``),
and the ROS-free bag reader it stands on (``dualarm_sim.recordings``).

The reader is checked against an independent CDR encoder (rosbags) without ROS; the
replay against a real sim-clock recording of the graph: unchanged, it reproduces every
recorded command; with another K_I it does not.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.recordings import decoded_messages
from dualarm_sim.recordings.cdr import decode_cdr, parse_definitions
from dualarm_sim.experiments.replay import Replayed, choose_row

PY = sys.executable


def replay(*args, timeout=300):
    return subprocess.run([PY, "-m", "dualarm_sim.experiments.replay", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


# ------------------------------------------------------------------ the reader, without ROS
JOINT_STATE = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def test_the_reader_decodes_what_an_independent_encoder_wrote():
    """A JointState (odd-length strings before float64 arrays: the alignment matters),
    serialized by rosbags, comes back field by field."""
    typesys = pytest.importorskip("rosbags.typesys")
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    JS, Header, Time = (store.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                  "builtin_interfaces/msg/Time"))
    import numpy as np

    msg = JS(header=Header(stamp=Time(sec=-1, nanosec=999_000_000), frame_id="w"), name=["a", "bcd", "efghi"],
             position=np.array([1.5, -2.0, 3.25]), velocity=np.array([], dtype=float), effort=np.array([7.0, 8.0, 9.0]))
    data = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    defs = parse_definitions("sensor_msgs/msg/JointState", JOINT_STATE)
    got = decode_cdr(defs, "sensor_msgs/msg/JointState", data)
    assert got == {"header": {"stamp": {"sec": -1, "nanosec": 999_000_000}, "frame_id": "w"},
                   "name": ["a", "bcd", "efghi"], "position": [1.5, -2.0, 3.25], "velocity": [],
                   "effort": [7.0, 8.0, 9.0]}


def test_the_pairing_is_read_from_the_recorded_internal_force_error():
    """A tick whose recorded e_FI is that of an older wrench row (a late sample on the wall
    clock) is replayed with that row and counted as late; one matching no row takes the rule's."""
    rows = {5: [(1.0, 2.0), (-3.0, 1.0)], 6: [(1.5, 2.0), (-3.0, 0.5)]}
    F_Id = (0.5, 0.5, -0.5, -0.5)
    e_FI_of = {j: [f - d for f, d in zip(MultiArmSystem.internal_force(r), F_Id)] for j, r in rows.items()}
    out = Replayed()
    assert choose_row(rows, e_FI_of[5], 6, F_Id, out) == (5, rows[5])
    assert (out.late, out.unmatched) == (1, 0)
    assert choose_row(rows, [9.0, 9.0, 9.0, 9.0], 6, F_Id, out) == (6, rows[6])
    assert (out.late, out.unmatched) == (1, 1)
    assert choose_row(rows, None, 6, F_Id, out) == (6, rows[6])  # --pairing rule


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    for args, want in (([tmp_path / "nosuch"], "nosuch: no such path"),
                       ([tmp_path, "--set", "controller.K_I"], "has no '='"),
                       ([tmp_path], "has no metadata.yaml and no .mcap file: not a bag")):
        out = replay(*args, "-o", tmp_path / "out")
        assert out.returncode == 2, out.stdout + out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and want in out.stderr, out.stderr


# ------------------------------------------------------------------ a real recording
_BAG = {}


def sim_bag(env, tmp_path_factory) -> Path:
    """One 2 s sim-clock recording of the graph, shared by the tests below."""
    if "bag" not in _BAG:
        d = tmp_path_factory.mktemp("replay_bag")
        out = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", "2", "--record",
                              str(d / "bag"), "--output", str(d / "run")], env=env, capture_output=True, text=True,
                             timeout=300)
        assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
        _BAG["bag"] = d / "bag"
    return _BAG["bag"]


@pytest.mark.ros
def test_the_reader_agrees_with_rosbags_on_a_recording(ros_env, tmp_path_factory):
    """Every message of the topics the replay reads, decoded by both readers, is equal."""
    from rosbags.highlevel import AnyReader

    bag = sim_bag(ros_env, tmp_path_factory)
    topics = ["/joint_states", "/arm1/wrench", "/joint_commands", "/reference/trajectory", "/parameter_events"]
    ours = [(t, m) for t, _log, _pub, _seq, m in decoded_messages(bag, topics=topics)]
    with AnyReader([bag]) as r:
        conns = [c for c in r.connections if c.topic in topics]
        theirs = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _ts, raw in r.messages(connections=conns)]
    assert [t for t, _ in ours] == [t for t, _ in theirs] and len(ours) > 6000
    for (topic, a), (_, b) in zip(ours, theirs):
        if topic in ("/joint_states", "/joint_commands"):
            assert (a["name"], a["position"], a["effort"]) == (list(b.name), list(b.position), list(b.effort))
            assert a["header"]["stamp"] == {"sec": b.header.stamp.sec, "nanosec": b.header.stamp.nanosec}
        elif topic == "/arm1/wrench":
            assert (a["wrench"]["force"]["x"], a["wrench"]["force"]["y"]) == (b.wrench.force.x, b.wrench.force.y)
        elif topic == "/reference/trajectory":
            assert [p["positions"] for p in a["points"]] == [list(p.positions) for p in b.points]
        else:
            assert [(p["name"], p["value"]["type"]) for p in a["new_parameters"]] == \
                [(p.name, p.value.type) for p in b.new_parameters]


@pytest.mark.ros
def test_an_unchanged_replay_of_a_sim_clock_bag_reproduces_every_command(ros_env, tmp_path_factory, tmp_path):
    bag = sim_bag(ros_env, tmp_path_factory)
    out = replay(bag, "-o", tmp_path / "r")
    assert out.returncode == 0, out.stdout + out.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    # The scenario comes from /controller's declarations when the recorder matched
    # /parameter_events before the composed graph declared them, else from run_all's record
    # in the bag's metadata: the same scenario either way (a discovery race, not a result).
    assert s["clock"] == "sim" and ("/parameter_events" in s["parameters"] or "run_all's record" in s["parameters"])
    assert s["ticks_replayed"] == 2001 and s["ticks_not_replayed"] == {} and s["late_wrench_rows"] == 0
    assert s["comparison"]["largest"]["diff_Nm"] <= 1e-12, out.stdout
    assert "largest difference: 0.000e+00 N*m" in out.stdout and out.stdout.strip().endswith(str(tmp_path / "r"))


@pytest.mark.ros
def test_a_changed_gain_changes_the_commands(ros_env, tmp_path_factory, tmp_path):
    bag = sim_bag(ros_env, tmp_path_factory)
    out = replay(bag, "--set", "controller.K_I=2.0", "-o", tmp_path / "r")
    assert out.returncode == 0, out.stdout + out.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["overrides"] == {"controller.K_I": 2.0}
    lg = s["comparison"]["largest"]
    assert lg["diff_Nm"] > 1e-3 and lg["t_s"] is not None, out.stdout
    bad = replay(bag, "--set", "controller.K_Iz=2", "-o", tmp_path / "bad")
    assert bad.returncode == 2 and "controller.K_Iz" in bad.stderr and "controller.K_I" in bad.stderr, bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
