"""Recording to rosbag2-compatible MCAP and analysing recordings: real processes over DDS,
each test on its own ROS_DOMAIN_ID with loopback-only discovery (fixture ``ros_env``).

The bags are read back with two third-party readers (``rosbags`` and ``mcap-ros2-support``)
and compared with what was published, field by field.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from graph_wait import child_pid, wait_for_bytes
from graph_wait import run_all as launch

from dualarm_sim.recordings import has_summary, raw_messages

pytestmark = pytest.mark.ros
PY = sys.executable
SINGLE_PUBLISHER = ("/joint_states", "/arm1/wrench", "/arm2/wrench", "/object/state", "/joint_commands",
                    "/controller/state", "/reference/trajectory",
                    "/reference/internal_force", "/clock")
TYPES = {"/joint_states": "sensor_msgs/msg/JointState", "/arm1/wrench": "geometry_msgs/msg/WrenchStamped",
         "/arm2/wrench": "geometry_msgs/msg/WrenchStamped", "/object/state": "nav_msgs/msg/Odometry",
         "/joint_commands": "sensor_msgs/msg/JointState", "/controller/state": "sensor_msgs/msg/JointState",
         "/reference/trajectory": "trajectory_msgs/msg/JointTrajectory",
         "/reference/internal_force": "trajectory_msgs/msg/JointTrajectory",
         "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray", "/clock": "rosgraph_msgs/msg/Clock",
         "/parameter_events": "rcl_interfaces/msg/ParameterEvent", "/viz/markers": "visualization_msgs/msg/MarkerArray"}


def run_all(env, *args, timeout=300):
    out = subprocess.run([PY, "-m", "dualarm_ros.run_all", *args], env=env, capture_output=True, text=True,
                         timeout=timeout)
    return out


def metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def recorder_stats(bag: Path) -> dict:
    return json.loads(metadata(bag)["custom_data"]["dualarm.recorder_stats"])


_RECORDINGS = {}


def recording_10s(env, tmp_path_factory) -> Path:
    """One 10 s sim-clock recording, shared by the tests that only read it."""
    if "10s" not in _RECORDINGS:
        d = tmp_path_factory.mktemp("rec10")
        out = run_all(env, "--clock", "sim", "--duration", "10", "--record", str(d / "bag"), "--output", str(d / "run"))
        assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
        _RECORDINGS["10s"] = (d / "bag", out.stdout)
    return _RECORDINGS["10s"][0]


# ------------------------------------------------------------------ comparisons
def _py_rclpy(m):
    """An rclpy message as nested plain Python (field order of the .msg)."""
    if hasattr(m, "get_fields_and_field_types"):
        return {f: _py_rclpy(getattr(m, f)) for f in m.get_fields_and_field_types()}
    if isinstance(m, (list, tuple, np.ndarray)) or type(m).__name__ == "array":
        return [_py_rclpy(v) for v in m]
    if isinstance(m, bytes):  # byte/char fields (DiagnosticStatus.level)
        return int.from_bytes(m, "little")
    return m.item() if isinstance(m, np.generic) else m


def _py_other(m):
    """A rosbags dataclass or mcap_ros2 dynamic message as nested plain Python."""
    if dataclasses.is_dataclass(m):  # rosbags: fields only (ROS field names are lower case, constants upper)
        return {f.name: _py_other(getattr(m, f.name)) for f in dataclasses.fields(m)
                if f.name != "__msgtype__" and not f.name.isupper()}
    if isinstance(m, (bytes, bytearray)):  # mcap_ros2: byte[] (ParameterValue.byte_array_value)
        return list(m)
    if hasattr(m, "__slots__") and not isinstance(m, (int, float, str)):
        return {f: _py_other(getattr(m, f)) for f in m.__slots__}
    if isinstance(m, (list, tuple, np.ndarray)):
        return [_py_other(v) for v in m]
    return m.item() if isinstance(m, np.generic) else m


def rclpy_decoded(bag: Path) -> list:
    from rclpy.serialization import deserialize_message

    from dualarm_ros.runtime.messages import get_message

    return [(topic, log, _py_rclpy(deserialize_message(data, get_message(ty))))
            for topic, ty, log, _pub, _seq, data in raw_messages(bag)]


# ------------------------------------------------------------------------ tests
def test_round_trip_with_two_third_party_readers(ros_env, tmp_path):
    """A 2 s sim-clock recording: rosbag2 layout, every message decoded by rosbags and by
    mcap_ros2 equal to rclpy's decoding of the same bytes, and to what run_all collected."""
    bag = tmp_path / "bag"
    out = run_all(ros_env, "--clock", "sim", "--duration", "2", "--record", str(bag), "--output", str(tmp_path / "run"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]

    md = metadata(bag)
    assert md["version"] == 9 and md["storage_identifier"] == "mcap" and md["ros_distro"] == "jazzy"
    assert md["relative_file_paths"] == ["bag_0.mcap"] and md["files"][0]["path"] == "bag_0.mcap"
    topics = {t["topic_metadata"]["name"]: t for t in md["topics_with_message_count"]}
    assert {n: t["topic_metadata"]["type"] for n, t in topics.items()} == TYPES
    for name, t in topics.items():
        tm = t["topic_metadata"]
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"].startswith("RIHS01_") and len(tm["type_description_hash"]) == 71, name
        assert tm["offered_qos_profiles"] and tm["offered_qos_profiles"][0]["reliability"] == "reliable", name
    assert topics["/reference/trajectory"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"

    # the MCAP: profile, encodings, compressed chunks, counts equal to metadata.yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}
        # (MCAP statistics leave out a channel with no message: /parameter_events may have none)
        counts = {c.topic: summary.statistics.channel_message_counts.get(c.id, 0) for c in summary.channels.values()}
        assert counts == {n: t["message_count"] for n, t in topics.items()}
        assert sum(counts.values()) == md["message_count"] > 7 * 2000  # seven 1 kHz streams, /clock included
        js_schema = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/JointState").data.decode()
        assert js_schema.index("\nMSG: std_msgs/Header\n") < js_schema.index("\nMSG: builtin_interfaces/Time\n")
        for c in summary.channels.values():
            assert yaml.safe_load(c.metadata["offered_qos_profiles"])[0]["history"] in ("unknown", "keep_last")
            assert c.metadata["topic_type_hash"] == topics[c.topic]["topic_metadata"]["type_description_hash"]
        mcap_ros2 = [(ch.topic, msg.log_time, _py_other(dec)) for _s, ch, msg, dec in reader.iter_decoded_messages()]

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as r:
        assert r.message_count == md["message_count"]
        assert {c.topic: c.msgcount for c in r.connections} == counts
        rosbags = [(c.topic, t, _py_other(store.deserialize_cdr(raw, c.msgtype))) for c, t, raw in r.messages()]

    ours = rclpy_decoded(bag)
    key = lambda item: (item[0], item[1], json.dumps(item[2], sort_keys=True, default=str))  # noqa: E731
    assert len(ours) == len(rosbags) == len(mcap_ros2) == md["message_count"]
    assert sorted(ours, key=key) == sorted(rosbags, key=key)
    assert sorted(ours, key=key) == sorted(mcap_ros2, key=key)

    # what was published: run_all's own subscription saw the same object states
    run = np.load(tmp_path / "run" / "run.npz")
    odom = {m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"]: m["pose"]["pose"]["position"]
            for topic, _t, m in ours if topic == "/object/state"}
    seen = [int(k) * 10**6 for k in run["x_all_ticks"]]
    assert len(seen) > 1900 and set(seen) <= set(odom)  # the bag holds every state run_all saw ...
    assert np.array_equal(np.array([(odom[t]["x"], odom[t]["y"]) for t in seen]), run["x_all"])  # ... bit for bit


def _encoder_measured(ctrl):
    """The controller as the ROS node runs it: the object state computed from the joint encoders."""
    from dualarm_sim.control.controllers import Measurement
    from dualarm_sim.model.sensing import object_state_from_joints

    class EncoderMeasured:
        def __init__(self):
            self.model = ctrl.model

        def reset(self):
            ctrl.reset()

        def __getattr__(self, name):  # out, state
            return getattr(ctrl, name)

        def update(self, t, dt, meas, ref):
            x, xd = object_state_from_joints(ctrl.model, meas.q, meas.qd)
            return ctrl.update(t, dt, Measurement(meas.t, x, xd, meas.q, meas.qd, meas.F_e), ref)

    return EncoderMeasured()


def test_analysis_equals_offline_simulation(ros_env, tmp_path_factory, tmp_path):
    """analyze on a 10 s sim-clock recording: the reproduction's metrics equal the offline
    simulation's (same sampling and delays, state measured from the encoders as the node
    does) to 1e-12 relative; figures, CSVs and loop timing are written."""
    from dualarm_sim.control.controllers import make_controller
    from dualarm_sim.analysis.metrics import summarize_result
    from dualarm_sim.params.scenario import load_scenario
    from dualarm_sim.simulation.simulator import simulate

    bag = recording_10s(ros_env, tmp_path_factory)
    out = subprocess.run([PY, "-m", "dualarm_ros.analyze", str(bag), "--output", str(tmp_path)], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads((tmp_path / "summary.json").read_text())
    sc = load_scenario("paper").with_overrides({"sim.duration": 10.0})
    want = summarize_result(simulate(sc, controller=_encoder_measured(make_controller(sc))))
    assert got["ticks"] == 10000 and got["duration_s"] == want["duration_s"] == 10.0
    for key in ("mse", "rmse_m", "settling_time_s", "internal_force_error_rms_N", "internal_force_error_max_N",
                "chattering_Nm", "effort_rms_Nm"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=0, err_msg=key)
    assert got["diverged"] is False
    lt = got["loop_timing"]
    assert lt["state_to_command_latency"]["n"] >= 10000 and 0 < lt["state_to_command_latency"]["p50_ms"] < 50
    assert lt["controller_period"]["n"] == 10000
    for topic in ("/joint_states", "/object/state", "/joint_commands", "/arm1/wrench"):
        assert got["messages"][topic]["ticks_without_message"] == 0 and got["messages"][topic]["seq_gaps"] == 0
    for fig in ("fig3_position_tracking", "fig4_tracking_error", "fig5_internal_force_error_arm1",
                "fig6_internal_force_error_arm2"):
        assert (tmp_path / f"{fig}.png").stat().st_size > 10000
    rows = (tmp_path / "csv" / "joint_states.csv").read_text().splitlines()
    assert len(rows) - 1 == got["messages"]["/joint_states"]["messages"]
    assert "position.arm1_joint1" in rows[0]
    assert "| `/joint_commands` |" in (tmp_path / "summary.md").read_text()


def test_zero_loss_on_a_10s_run(ros_env, tmp_path_factory):
    """Every message the publishers sent is in the bag: per topic the DDS sequence numbers run
    1..N without a gap and N equals the bag's count; the plant's and controller's reported
    steps and commands are all there, each tick exactly once."""
    bag = recording_10s(ros_env, tmp_path_factory)
    md = metadata(bag)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in md["topics_with_message_count"]}
    stats = recorder_stats(bag)
    seqs, stamps, diags = {}, {}, {}
    from rclpy.serialization import deserialize_message

    from diagnostic_msgs.msg import DiagnosticArray
    from dualarm_ros.runtime.messages import get_message

    for topic, ty, _log, _pub, seq, data in raw_messages(bag):
        seqs.setdefault(topic, []).append(seq)
        if topic == "/diagnostics":
            for st in deserialize_message(data, DiagnosticArray).status:
                diags[st.name] = {kv.key: kv.value for kv in st.values}
        elif topic in ("/joint_states", "/joint_commands", "/clock", "/arm1/wrench", "/arm2/wrench", "/object/state"):
            m = deserialize_message(data, get_message(ty))
            s = m.clock if topic == "/clock" else m.header.stamp
            stamps.setdefault(topic, []).append((s.sec * 10**9 + s.nanosec) // 10**6)
    for topic in SINGLE_PUBLISHER:
        s = sorted(seqs[topic])
        first = s[0]
        # the plant sends /clock at t = 0 while it starts up, possibly before any subscriber matched
        assert first == 1 or (topic == "/clock" and first == 2), (topic, first)
        assert s == list(range(first, s[-1] + 1)), topic           # no gap, none twice
        assert counts[topic] == len(s) == stats[topic]["received"], topic
        assert stats[topic]["seq_gaps"] == 0 and stats[topic]["first_seq"] == first, topic
    # the counts the publishers report (last /diagnostics in the bag)
    plant, ctrl = diags["dualarm/plant"], diags["dualarm/controller"]
    steps, commands = int(plant["steps"]), int(ctrl["commands"])
    assert steps > 5000 and commands > 5000
    js = stamps["/joint_states"]
    assert sorted(t for t in js if 1 <= t <= steps) == list(range(1, steps + 1))
    assert sorted(t for t in stamps["/joint_commands"] if t < commands) == list(range(commands))
    assert sorted(t for t in stamps["/clock"] if 1 <= t <= steps) == list(range(1, steps + 1))
    assert sorted(t for t in stamps["/object/state"] if 1 <= t <= steps) == list(range(1, steps + 1))
    for topic in ("/arm1/wrench", "/arm2/wrench"):  # the sample of tick k - 1 comes with state k
        assert sorted(t for t in stamps[topic] if 0 <= t < steps) == list(range(steps)), topic
    # the whole run: every tick 0..10000 once in the command stream
    assert sorted(stamps["/joint_commands"]) == list(range(10001))
    for key, value in {**plant, **ctrl}.items():  # publishers that report per-topic sent counts
        if key.startswith("sent: "):
            topic = key[6:]
            # sent before the recorder matched (only /clock at t = 0): DDS numbered them
            early = min(seqs[topic]) - 1 if topic in seqs else 0
            assert counts[topic] == int(value) - early, key


def test_sigint_mid_run_gives_a_complete_bag(ros_env, tmp_path):
    bag = tmp_path / "bag"
    ra = launch(["--clock", "sim", "--duration", "60", "--record", str(bag)], ros_env, start_new_session=True)
    try:
        wait_for_bytes(bag / "bag_0.mcap", 600_000)
        os.killpg(ra.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        out = ra.finish(120)
    finally:
        if ra.proc.poll() is None:
            os.killpg(ra.pid, signal.SIGKILL)
            ra.proc.wait()
    assert ra.returncode == 130, out[-2000:]
    assert has_summary(bag / "bag_0.mcap")
    md = metadata(bag)
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        n = sum(1 for _ in r.messages())
        assert n == r.message_count == md["message_count"] > 5000
    # Loss by sequence numbers where one publisher writes the topic (several, as on
    # /diagnostics, interleave their own numbers: the recorder's own total skips those too).
    single = {topic: st for topic, st in recorder_stats(bag).items() if st["publishers"] <= 1}
    assert "/joint_states" in single and "/joint_commands" in single, sorted(single)
    for topic, st in single.items():
        assert st["seq_gaps"] == 0, topic


def test_sigkill_mid_run_then_repair(ros_env, tmp_path):
    """After SIGKILL the bag has no summary and no metadata.yaml; --repair makes it readable
    by both readers, losing at most the open chunk (the last flush interval)."""
    bag = tmp_path / "bag"
    ra = launch(["--clock", "sim", "--duration", "60", "--record", str(bag)], ros_env)
    try:
        rec = child_pid(ra.pid, "dualarm_ros.record")
        wait_for_bytes(bag / "bag_0.mcap", 600_000)
        time.sleep(0.5)  # half a second more recording before the kill (not a readiness wait)
        killed_at = time.time_ns()
        os.kill(rec, signal.SIGKILL)
        ra.wait_line(r"recorder exited with code -9", "the launcher noticing the recorder's death")
        ra.proc.send_signal(signal.SIGINT)
        out = ra.finish(120)
    finally:
        ra.kill()
    assert "recorder exited with code -9" in out and "--repair" in out, out[-2000:]
    assert not (bag / "metadata.yaml").exists() and not has_summary(bag / "bag_0.mcap")

    rep = subprocess.run([PY, "-m", "dualarm_ros.record", "--repair", str(bag)], env=ros_env, capture_output=True, text=True,
                         timeout=120)
    assert rep.returncode == 0, rep.stderr
    assert has_summary(bag / "bag_0.mcap")
    md = metadata(bag)
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        assert sum(1 for _ in r.messages()) == r.message_count == md["message_count"] > 3000
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    last_pub, seqs = 0, {}
    with open(bag / "bag_0.mcap", "rb") as f:
        for _s, ch, msg, _dec in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            last_pub = max(last_pub, msg.publish_time)
            seqs.setdefault(ch.topic, []).append(msg.sequence)
    for topic in ("/joint_states", "/joint_commands", "/arm1/wrench", "/object/state"):
        s = sorted(seqs[topic])
        assert s == list(range(1, s[-1] + 1)), topic  # only the tail is missing
    # the recorder closes a chunk every second: what is lost is at most the last ~1 s
    assert killed_at - last_pub < 2.0e9, (killed_at - last_pub) / 1e9


def test_unusable_bag_directory_is_refused_at_start_up(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    cases = [(full, [], "the directory exists and is not empty"),
             (tmp_path / "small", ["--min-free-mb", "1e12"], "MiB required"),
             (tmp_path / "f.txt", [], "exists and is not a directory")]
    (tmp_path / "f.txt").write_text("")
    if os.geteuid() != 0:  # root may write anywhere
        cases.append((ro / "bag", [], "Permission denied"))
    for path, extra, reason in cases:
        out = subprocess.run([PY, "-m", "dualarm_ros.record", str(path), *extra], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 2, (path, out.stderr)
        assert str(path) in out.stderr and reason in out.stderr, out.stderr
