"""The bag package without ROS nodes: bags written by BagWriter, read back by PyYAML and by
the two third-party readers the project tests with (``rosbags``, ``mcap-ros2-support``),
the YAML laid out as yaml-cpp writes it, the compression names, and repair.

What rosbag2 Jazzy itself reads is in rosbag2_storage ``yaml.hpp`` and ``qos.cpp``
(see :mod:`dualarm_ros.bag.metadata`); the known-answer text below is that layout.
"""

import json
import shutil

import pytest
import yaml
from rclpy.duration import Duration, Infinite
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from dualarm_ros.bag import (COMPRESSION, BagError, BagWriter, dump_yaml, message_definition, qos_node, qos_string,
                             repair)
from dualarm_sim.recordings import has_summary, raw_messages
from dualarm_ros.runtime.cdr import encode

T0 = 1_700_000_000_123_456_789  # log time of the first message, ns
INF = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE


def _messages():
    """(topic, type, rclpy message) of a small recording, one topic per QoS case."""
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    out = []
    for k in range(5):
        js = JointState(name=["arm1_joint1", "arm1_joint2"], position=[0.1 * k, -0.2], velocity=[1.0, 2.0],
                        effort=[3.0, -4.5])
        js.header.stamp.sec, js.header.stamp.nanosec = 1, k * 1_000_000
        w = WrenchStamped()
        w.header.frame_id = "arm1_tool"
        w.wrench.force.x = 0.5 * k
        out += [("/joint_states", "sensor_msgs/msg/JointState", js),
                ("/arm1/wrench", "geometry_msgs/msg/WrenchStamped", w),
                ("/effort_controller/commands", "std_msgs/msg/Float64MultiArray", Float64MultiArray(data=[k, -k])),
                ("/clock", "rosgraph_msgs/msg/Clock", Clock())]
    traj = JointTrajectory(joint_names=["arm1_joint1"], points=[JointTrajectoryPoint(positions=[1.0])])
    return [("/reference/trajectory", "trajectory_msgs/msg/JointTrajectory", traj)] + out


# The offered profiles per topic (rclpy), and what rosbags must read from them.
PROFILES = {
    # as get_publishers_info_by_topic reports the project's publishers (history unknown, depth 0)
    "/joint_states": [QoSProfile(history=HistoryPolicy.UNKNOWN, depth=0, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE, deadline=Infinite, lifespan=Infinite,
                                 liveliness=LivelinessPolicy.AUTOMATIC, liveliness_lease_duration=Infinite)],
    "/reference/trajectory": [QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL)],
    "/effort_controller/commands": [QoSProfile(
        history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Duration(seconds=0.5),
        lifespan=Duration(seconds=2, nanoseconds=5), liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
        liveliness_lease_duration=Duration(seconds=3), avoid_ros_namespace_conventions=True)],
    "/arm1/wrench": [QoSProfile(depth=10), QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)],
    "/clock": [],  # a topic whose publisher was not discovered
}
ZERO = QosTime(0, 0)
ROSBAGS_QOS = {
    "/joint_states": [Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.VOLATILE, INF, INF,
                          QosLiveliness.AUTOMATIC, INF, False)],
    "/reference/trajectory": [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                                  ZERO, ZERO, QosLiveliness.SYSTEM_DEFAULT, ZERO, False)],
    "/effort_controller/commands": [Qos(QosHistory.KEEP_ALL, 10, QosReliability.BEST_EFFORT, QosDurability.VOLATILE,
                                        QosTime(0, 500_000_000), QosTime(2, 5), QosLiveliness.MANUAL_BY_TOPIC,
                                        QosTime(3, 0), True)],
    "/arm1/wrench": [Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, ZERO, ZERO,
                         QosLiveliness.SYSTEM_DEFAULT, ZERO, False),
                     Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE, ZERO, ZERO,
                         QosLiveliness.SYSTEM_DEFAULT, ZERO, False)],
    "/clock": [],
}
CUSTOM = {"dualarm.recorder_stats": json.dumps({"/clock": {"received": 5, "seq_gaps": 0}}, separators=(",", ":")),
          "dualarm.note": "2 arms: caf\u00e9, \"quoted\"\n"}


def _write_bag(bag_dir, compression="zstd", close=True):
    """A bag of :func:`_messages`; returns (writer, [(topic, log_ns, message)])."""
    w = BagWriter(bag_dir, compression=compression, min_free_bytes=0, custom_data=CUSTOM)
    channels, sent = {}, []
    for i, (topic, ty, msg) in enumerate(_messages()):
        if topic not in channels:
            channels[topic] = w.add_topic(topic, ty, [qos_node(q) for q in PROFILES[topic]], f"RIHS01_{i:064x}")
        log = T0 + 1_000_000 * i
        w.write(channels[topic], encode(msg), log, log - 500, sequence=i + 1)
        sent.append((topic, log, msg))
    if close:
        w.close()
    return w, sent


def _plain(m):
    """An rclpy message, rosbags dataclass or mcap_ros2 message as nested plain Python."""
    import dataclasses

    if hasattr(m, "get_fields_and_field_types"):
        return {f: _plain(getattr(m, f)) for f in m.get_fields_and_field_types()}
    if dataclasses.is_dataclass(m):
        return {f.name: _plain(getattr(m, f.name)) for f in dataclasses.fields(m)
                if f.name != "__msgtype__" and not f.name.isupper()}  # fields, not constants
    if hasattr(m, "__slots__") and not isinstance(m, (int, float, str)):
        return {f: _plain(getattr(m, f)) for f in m.__slots__}
    if isinstance(m, (list, tuple)) or type(m).__name__ in ("array", "ndarray"):
        return [_plain(v) for v in m]
    return m.item() if hasattr(m, "item") else m


# ------------------------------------------------------------------------ tests
def test_metadata_and_qos_read_back_with_pyyaml_rosbags_and_mcap_ros2(tmp_path, monkeypatch):
    """metadata.yaml, the channels' offered_qos_profiles strings and the serialized_metadata
    records: PyYAML reads back the very dicts written; rosbags reads the same QoS from the
    metadata.yaml sequence and from the channel string; both readers decode every message."""
    monkeypatch.setenv("ROS_DISTRO", "jazzy")
    w, sent = _write_bag(tmp_path / "bag")
    md = w.metadata()
    bag = tmp_path / "bag"
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]

    text = (bag / "metadata.yaml").read_text(encoding="utf-8")
    assert yaml.safe_load(text) == {"rosbag2_bagfile_information": md}
    assert md["custom_data"] == CUSTOM and md["message_count"] == len(sent) == 21
    assert md["starting_time"]["nanoseconds_since_epoch"] == T0 and md["duration"]["nanoseconds"] == 20_000_000
    for t in md["topics_with_message_count"]:  # version 9: a sequence in metadata.yaml, not a string
        tm = t["topic_metadata"]
        assert isinstance(tm["offered_qos_profiles"], list)
        assert tm["offered_qos_profiles"] == [qos_node(q) for q in PROFILES[tm["name"]]]

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for c in summary.channels.values():
            s = c.metadata["offered_qos_profiles"]
            assert isinstance(s, str) and s == qos_string([qos_node(q) for q in PROFILES[c.topic]])
            assert yaml.safe_load(s) == [qos_node(q) for q in PROFILES[c.topic]]
        records = [yaml.safe_load(m.metadata["serialized_metadata"]) for m in reader.iter_metadata()
                   if m.name == "rosbag2"]
        assert len(records) == 2 and records[-1] == md  # at open (empty) and at close
        assert records[0]["message_count"] == 0 and records[0]["topics_with_message_count"] == []
        by_mcap_ros2 = [(ch.topic, msg.log_time, _plain(dec)) for _s, ch, msg, dec in reader.iter_decoded_messages()]
    assert by_mcap_ros2 == [(topic, log, _plain(m)) for topic, log, m in sent]

    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as r:  # its QoS and counts come from metadata.yaml
        assert r.message_count == len(sent) and r.start_time == T0 and r.ros_distro == "jazzy"
        assert {c.topic: c.ext.offered_qos_profiles for c in r.connections} == ROSBAGS_QOS
        assert {c.topic: c.msgcount for c in r.connections} == {t: [s[0] for s in sent].count(t) for t in PROFILES}
        assert {c.topic: c.digest for c in r.connections} == {
            t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
            for t in md["topics_with_message_count"]}
        by_rosbags = [(c.topic, t, _plain(store.deserialize_cdr(raw, c.msgtype))) for c, t, raw in r.messages()]
    assert by_rosbags == [(topic, log, _plain(m)) for topic, log, m in sent]
    mcap = McapReader(bag / "bag_0.mcap")  # its QoS come from the channel strings
    mcap.open()
    try:
        assert {c.topic: c.ext.offered_qos_profiles for c in mcap.connections} == ROSBAGS_QOS
    finally:
        mcap.close()


KNOWN_METADATA_YAML = """\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 0
  starting_time:
    nanoseconds_since_epoch: 1700000000123456789
  message_count: 1
  topics_with_message_count:
    - topic_metadata:
        name: /reference/trajectory
        type: trajectory_msgs/msg/JointTrajectory
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 0
              nsec: 0
            liveliness: automatic
            liveliness_lease_duration:
              sec: 0
              nsec: 500000000
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_00
      message_count: 1
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: ""
      message_count: 0
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - bag_0.mcap
  files:
    - path: bag_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000123456789
      duration:
        nanoseconds: 0
      message_count: 1
  custom_data:
    dualarm.recorder_stats: "{\\"/clock\\":{\\"received\\":0}}"
    "key: with colon": "yes"
  ros_distro: jazzy"""


def test_metadata_yaml_is_laid_out_as_yaml_cpp_writes_it(tmp_path, monkeypatch):
    """Known answer: block style in yaml.hpp's key order, sequences indented under their key,
    empty values as ``""`` and ``[]``, infinite durations as RMW_DURATION_INFINITE, strings
    that would read back as something else double-quoted, no trailing newline."""
    monkeypatch.setenv("ROS_DISTRO", "jazzy")
    from trajectory_msgs.msg import JointTrajectory

    w = BagWriter(tmp_path / "bag", min_free_bytes=0,
                  custom_data={"dualarm.recorder_stats": '{"/clock":{"received":0}}', "key: with colon": "yes"})
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     deadline=Infinite, liveliness=LivelinessPolicy.AUTOMATIC,
                     liveliness_lease_duration=Duration(seconds=0.5))
    ch = w.add_topic("/reference/trajectory", "trajectory_msgs/msg/JointTrajectory", [qos_node(qos)], "RIHS01_00")
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [], "")
    w.write(ch, encode(JointTrajectory()), T0, T0)
    md = w.close()
    assert (tmp_path / "bag" / "metadata.yaml").read_text(encoding="utf-8") == KNOWN_METADATA_YAML
    assert yaml.safe_load(KNOWN_METADATA_YAML)["rosbag2_bagfile_information"] == md
    # the channel string is the same sequence at the top level (serialize_rclcpp_qos_vector)
    assert qos_string([qos_node(qos)]) == "\n".join(
        line[10:] for line in KNOWN_METADATA_YAML.splitlines()[14:29])
    assert qos_string([]) == "[]"


def test_dump_yaml_round_trips_awkward_strings():
    """Strings a plain scalar would turn into another type or break are quoted, so
    PyYAML (and ruamel, which rosbags uses) read back exactly what was written."""
    from ruamel.yaml import YAML

    node = {"custom_data": {"empty": "", "bool": "true", "Bool": "On", "null": "~", "int": "0123", "float": "1.5",
                            "time": "2024-01-02T03:04:05+0100", "dash": "-x", "colon": "a: b", "hash": "a #b",
                            "quote": 'say "hi"', "newline": "a\nb", "tab": "a\tb", "unicode": "caf\u00e9 \u2603",
                            "n": "y", "y": None, "list in list": [[], [1]], "dict": {}},
            "ints": [0, -1, 2**63 - 1], "flags": [True, False]}
    text = dump_yaml(node)
    assert not text.endswith("\n") and "&id" not in text and text.isascii()
    assert yaml.safe_load(text) == node
    assert YAML(typ="safe").load(text) == node
    shared = [{"a": 1}]  # one object twice: written twice, no anchor/alias
    assert dump_yaml({"p": shared, "q": shared}) == "p:\n  - a: 1\nq:\n  - a: 1"


def test_empty_bag_reads_back(tmp_path):
    """No topic, no message: rosbag2's empty-bag metadata (the largest time point, duration 0)."""
    md = BagWriter(tmp_path / "bag", min_free_bytes=0).close()
    assert md["starting_time"]["nanoseconds_since_epoch"] == 2**63 - 1 and md["duration"]["nanoseconds"] == 0
    assert md["custom_data"] is None and md["topics_with_message_count"] == []
    text = (tmp_path / "bag" / "metadata.yaml").read_text()
    assert "  custom_data: ~\n" in text and "  topics_with_message_count: []\n" in text
    assert yaml.safe_load(text)["rosbag2_bagfile_information"] == md
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "bag") as r:
        assert r.message_count == 0 and r.connections == [] and list(r.messages()) == []


@pytest.mark.parametrize("name", sorted(COMPRESSION))
def test_each_compression_name_is_used_by_writer_and_repair(tmp_path, name):
    """One table: the writer's chunks and a repair's rewritten chunks carry the named compression."""
    from mcap.reader import make_reader

    def chunk_compressions(path):
        with open(path, "rb") as f:
            return {c.compression for c in make_reader(f).get_summary().chunk_indexes}

    expected = {"none": ""}.get(name, name)
    _write_bag(tmp_path / "bag", compression=name)
    assert chunk_compressions(tmp_path / "bag" / "bag_0.mcap") == {expected}
    w, sent = _write_bag(tmp_path / "killed", compression="zstd", close=False)
    w.flush()
    (tmp_path / "cut").mkdir()
    shutil.copy(w.path, tmp_path / "cut" / "cut_0.mcap")  # as a SIGKILL leaves it: no summary
    w.close()
    rep = repair(tmp_path / "cut", compression=name)
    assert rep["rewritten"] and rep["messages_salvaged"] == len(sent)
    assert chunk_compressions(tmp_path / "cut" / "cut_0.mcap") == {expected}


@pytest.mark.parametrize("make", [lambda p: BagWriter(p / "bag", compression="gzip", min_free_bytes=0),
                                  lambda p: repair(p, compression="ZSTD")], ids=["writer", "repair"])
def test_unknown_compression_is_refused_naming_value_and_allowed(tmp_path, make):
    with pytest.raises(BagError, match=r"compression '(gzip|ZSTD)' unknown: allowed are 'zstd', 'lz4', 'none'"):
        make(tmp_path)
    assert not (tmp_path / "bag").exists()  # refused before anything is created


def test_repair_after_a_kill_mid_chunk(tmp_path):
    """A file cut inside its open chunk, without metadata.yaml: repair keeps every flushed
    message, rebuilds metadata.yaml (QoS, hashes, custom_data of the rosbag2 record) and
    both readers open the result."""
    w, sent = _write_bag(tmp_path / "rec", close=False)
    w.flush()
    flushed = len(sent)
    size = w.path.stat().st_size
    topic, _ty, msg = _messages()[1]
    cid = next(c for c, t in w.topics.items() if t["name"] == topic)
    for i in range(50):  # the next chunk, which the kill cuts short
        w.write(cid, encode(msg), T0 + 10**9 + i, T0 + 10**9 + i)
    w.flush()
    (tmp_path / "bag").mkdir()
    data = w.path.read_bytes()
    assert data[size] == 0x06  # the chunk record (opcode, uint64 length, ...): cut in its middle
    chunk_length = int.from_bytes(data[size + 1:size + 9], "little")
    (tmp_path / "bag" / "bag_0.mcap").write_bytes(data[:size + 9 + chunk_length // 2])
    w.close()
    assert not has_summary(tmp_path / "bag" / "bag_0.mcap")

    rep = repair(tmp_path / "bag")
    assert rep["rewritten"] and rep["message_count"] == flushed and rep["salvage_stopped_at"]
    assert has_summary(tmp_path / "bag" / "bag_0.mcap")
    md = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert md["message_count"] == flushed and md["starting_time"]["nanoseconds_since_epoch"] == T0
    assert {k: v for k, v in md["custom_data"].items() if k != "dualarm.repaired"} == CUSTOM
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in md["topics_with_message_count"]}
    assert {n: t["offered_qos_profiles"] for n, t in topics.items()} == {
        n: [qos_node(q) for q in p] for n, p in PROFILES.items()}
    assert [(t, log) for t, _ty, log, *_ in raw_messages(tmp_path / "bag")] == [(t, log) for t, log, _ in sent]
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "bag") as r:
        assert r.message_count == flushed == sum(1 for _ in r.messages())
        assert {c.topic: c.ext.offered_qos_profiles for c in r.connections} == ROSBAGS_QOS


def test_message_definition_is_rosbag2s_full_text():
    """JointState's schema: its .msg, then each dependency once after the 80 '=' line,
    depth first (Header before the Time it uses)."""
    text = message_definition("sensor_msgs/msg/JointState")
    parts = text.split("\n" + "=" * 80 + "\n")
    assert [p.splitlines()[0] for p in parts[1:]] == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert "float64[] position" in parts[0] and "builtin_interfaces/Time stamp" in parts[1]
    with pytest.raises(BagError, match="not understood"):
        message_definition("JointState")


def test_docstring_examples():
    """The package's doctests (``dualarm_ros/bag`` is not among pytest's doctest paths)."""
    import doctest

    from dualarm_ros.bag import compression, metadata

    for module in (compression, metadata):
        failures, tried = doctest.testmod(module)
        assert tried and not failures, module.__name__
