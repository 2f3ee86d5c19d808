"""The lean MCAP writer (``dualarm_ros.bag.mcap_writer``) against the ``mcap`` library's Writer.

The same recording, call for call, is written twice through :class:`BagWriter`: once as the
bag writer did before the lean writer (the library's ``Writer``, chunks closed by the bag
writer at ``chunk_bytes`` of Message records and at every flush), once as it does now. The
two bags must read the same, record for record and message for message, with the library's
readers, with ``rosbags``, with both of the project's readers, and after a kill and
``repair``; and the lean one's indexes and summary CRC must be right where they point.
"""

import random
import shutil
import struct
import zlib

import pytest
import yaml

import dualarm_ros.bag.writer as writer_module
from dualarm_ros.bag import BagWriter, compression_type, qos_node, repair
from dualarm_sim.recordings import decoded_messages, raw_messages
from dualarm_ros.runtime.cdr import encode

T0 = 1_700_000_000_000_000_000
CHUNK_BYTES = 24 * 1024


class LibraryWriter:
    """The ``mcap`` library's Writer, driven as BagWriter drove it before the lean writer."""

    def __init__(self, stream, compression: str, chunk_bytes: int):
        from mcap.writer import Writer

        self._file = stream
        self._w = Writer(stream, chunk_size=1 << 62, compression=compression_type(
            {"": "none"}.get(compression, compression)), enable_crcs=True)
        self.chunk_bytes = chunk_bytes
        self._open_bytes = 0
        self.counts, self.first, self.last = {}, None, None

    def start(self, profile, library):
        self._w.start(profile=profile, library=library)

    def register_schema(self, name, encoding, data):
        return self._w.register_schema(name, encoding, data)

    def register_channel(self, topic, message_encoding, schema_id, metadata):
        return self._w.register_channel(topic, message_encoding, schema_id, metadata)

    def add_metadata(self, name, data):
        self.flush()
        self._w.add_metadata(name, data)

    def add_messages(self, batch):
        for cid, log, pub, seq, data in batch:
            self._w.add_message(cid, log, data, pub, seq)
            self.counts[cid] = self.counts.get(cid, 0) + 1
            self.first = log if self.first is None or log < self.first else self.first
            self.last = log if self.last is None or log > self.last else self.last
            self._open_bytes += len(data) + 31
            if self._open_bytes >= self.chunk_bytes:
                self.flush()

    def statistics(self):
        return dict(self.counts), self.first, self.last

    def flush(self):
        self._open_bytes = 0
        self._w.flush()
        self._file.flush()

    def finish(self):
        self._w.finish()


def _message(rng, type_name, k):
    """A message of ``type_name`` with random numbers (and sizes, for arrays), as CDR."""
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    if type_name == "sensor_msgs/msg/JointState":
        n = rng.choice((4, 6))
        m = JointState(name=[f"j{i}" for i in range(n)], position=[rng.uniform(-3, 3) for _ in range(n)],
                       velocity=[rng.gauss(0, 1) for _ in range(n)], effort=[rng.gauss(0, 9) for _ in range(n)])
    elif type_name == "geometry_msgs/msg/WrenchStamped":
        m = WrenchStamped()
        m.header.frame_id = "arm1_tool"
        m.wrench.force.x, m.wrench.torque.z = rng.gauss(0, 5), rng.gauss(0, 1)
    elif type_name == "nav_msgs/msg/Odometry":
        m = Odometry(child_frame_id="object")
        m.pose.pose.position.x = rng.uniform(0, 1)
    elif type_name == "std_msgs/msg/Float64MultiArray":
        m = Float64MultiArray(data=[rng.gauss(0, 1) for _ in range(rng.randrange(0, 40))])
    elif type_name == "rosgraph_msgs/msg/Clock":
        m = Clock()
        m.clock.sec, m.clock.nanosec = k // 1000, (k % 1000) * 1_000_000
    else:  # a reference window: tens of kB, crosses the chunk size inside a batch
        m = JointTrajectory(joint_names=["a", "b"], points=[JointTrajectoryPoint(positions=[rng.random(), k])
                                                             for _ in range(rng.randrange(1, 600))])
    if type_name != "rosgraph_msgs/msg/Clock" and hasattr(m, "header"):
        m.header.stamp.sec, m.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
    return encode(m)


TOPICS = [("/joint_states", "sensor_msgs/msg/JointState"), ("/arm1/wrench", "geometry_msgs/msg/WrenchStamped"),
          ("/arm2/wrench", "geometry_msgs/msg/WrenchStamped"), ("/object/state", "nav_msgs/msg/Odometry"),
          ("/joint_commands", "sensor_msgs/msg/JointState"),
          ("/effort_controller/commands", "std_msgs/msg/Float64MultiArray"), ("/clock", "rosgraph_msgs/msg/Clock"),
          ("/reference/trajectory", "trajectory_msgs/msg/JointTrajectory")]


def _record(bag_dir, compression, seed=7, kill_copy=None):
    """A recording as the recorder makes one: topics registered before, between and after
    messages (one never written), batches per subscription with log times out of order,
    sequences past uint32, flushes at random points. Returns the writer's metadata."""
    from rclpy.qos import QoSProfile

    rng = random.Random(seed)
    w = BagWriter(bag_dir, compression=compression, chunk_bytes=CHUNK_BYTES, min_free_bytes=0,
                  custom_data={"dualarm.note": "equivalence"})
    qos = [qos_node(QoSProfile(depth=10))]
    cids = {}
    for i, (topic, ty) in enumerate(TOPICS[:5]):
        cids[topic] = w.add_topic(topic, ty, qos, f"RIHS01_{i:064x}")
    seq = {t: (2**32 - 30 if t == "/arm2/wrench" else 0) for t, _ in TOPICS}
    k = 0
    for step in range(240):
        if step == 40:
            for i, (topic, ty) in enumerate(TOPICS[5:], start=5):
                cids[topic] = w.add_topic(topic, ty, qos if topic != "/clock" else [], f"RIHS01_{i:064x}")
        batch = []
        for topic, ty in TOPICS:  # one drain: subscription after subscription
            if topic not in cids or (topic == "/reference/trajectory" and step % 50):
                continue
            for _ in range(rng.randrange(0, 6)):
                k += 1
                seq[topic] += 1
                log = T0 + k * 170_000 + rng.randrange(-400_000, 400_000)
                batch.append((cids[topic], log, log - rng.randrange(0, 90_000), seq[topic] & 0xFFFFFFFF,
                              _message(rng, ty, k)))
        if step % 3:
            w.write_batch(batch)
        else:  # the one-message call
            for cid, log, pub, s, data in batch:
                w.write(cid, data, log, pub, s)
        if rng.random() < 0.03:  # the flush interval; most chunks close at CHUNK_BYTES, inside a batch
            w.flush()
        if kill_copy is not None and step == 150:
            w.flush()
            kill_copy.mkdir()
            shutil.copy(w.path, kill_copy / f"{kill_copy.name}_0.mcap")  # as a SIGKILL leaves it
    w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", qos, "")  # after the last message
    return w.close()


def _both(tmp_path, monkeypatch, compression, kill=False):
    """(library bag, lean bag) of the same recording, ``lib/bag`` and ``lean/bag`` (with
    ``kill``, also the copies ``lib/cut`` and ``lean/cut``)."""
    for name in ("lib", "lean"):
        (tmp_path / name).mkdir()
        with monkeypatch.context() as m:
            if name == "lib":
                m.setattr(writer_module, "McapWriter", LibraryWriter)
            _record(tmp_path / name / "bag", compression, kill_copy=tmp_path / name / "cut" if kill else None)
    return tmp_path / "lib" / "bag", tmp_path / "lean" / "bag"


def _records(path):
    """Every record of an MCAP file in file order (chunks opened), file offsets made relative
    to the end of the Header record, the Header's library string and the summary CRC left out."""
    import dataclasses

    from mcap.records import ChunkIndex, Footer, Header, MetadataIndex, SummaryOffset
    from mcap.stream_reader import StreamReader

    data = path.read_bytes()
    base = 8 + 9 + int.from_bytes(data[9:17], "little")  # magic, Header opcode + length + body
    out = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=False, validate_crcs=True).records:
            d = dataclasses.asdict(rec)
            if isinstance(rec, Header):
                d.pop("library")
            elif isinstance(rec, ChunkIndex):
                d["chunk_start_offset"] -= base
                d["message_index_offsets"] = {c: o - base for c, o in rec.message_index_offsets.items()}
            elif isinstance(rec, MetadataIndex):
                d["offset"] -= base
            elif isinstance(rec, SummaryOffset):
                d["group_start"] -= base
            elif isinstance(rec, Footer):
                d = {"summary_start": rec.summary_start - base, "summary_offset_start": rec.summary_offset_start - base}
            out.append((type(rec).__name__, d))
    return out


def _summary(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        st = s.statistics
        chunks = [(c.message_start_time, c.message_end_time, c.compression, c.uncompressed_size,
                   c.compressed_size, sorted(c.message_index_offsets)) for c in s.chunk_indexes]
        return {"profile": r.get_header().profile,
                "schemas": {i: (x.name, x.encoding, x.data) for i, x in s.schemas.items()},
                "channels": {i: (c.topic, c.message_encoding, c.schema_id, c.metadata) for i, c in s.channels.items()},
                "statistics": (st.message_count, st.schema_count, st.channel_count, st.attachment_count,
                               st.metadata_count, st.chunk_count, st.message_start_time, st.message_end_time,
                               dict(st.channel_message_counts)),
                "chunks": chunks,
                "metadata": [(m.name, m.metadata) for m in r.iter_metadata()],
                "messages_in_file_order": [(c.topic, m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                                           for _s, c, m in r.iter_messages(log_time_order=False)],
                "messages": [(c.topic, m.sequence, m.log_time, m.publish_time, m.data)
                             for _s, c, m in r.iter_messages()]}


def _rosbags(bag):
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.storage_mcap import McapReader

    with Reader(bag) as r:
        conns = sorted((c.topic, c.msgtype, c.msgcount, c.digest, repr(c.ext.offered_qos_profiles))
                       for c in r.connections)
        msgs = [(c.topic, t, raw) for c, t, raw in r.messages()]
        head = (r.message_count, r.start_time, r.end_time, r.duration)
    mcap = McapReader(bag / f"{bag.name}_0.mcap")
    mcap.open()
    try:
        direct = [(c.topic, t, raw) for c, t, raw in mcap.messages(mcap.connections)]
        direct_conns = sorted((c.topic, c.msgtype, repr(c.ext.offered_qos_profiles)) for c in mcap.connections)
    finally:
        mcap.close()
    return conns, msgs, head, direct, direct_conns


def _ours(bag):
    return list(raw_messages(bag)), list(decoded_messages(bag))


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_lean_writer_reads_as_the_mcap_library_writes(tmp_path, monkeypatch, compression):
    lib, lean = _both(tmp_path, monkeypatch, compression)
    assert (lib / "metadata.yaml").read_text() == (lean / "metadata.yaml").read_text()
    md = yaml.safe_load((lean / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert md["message_count"] > 3000 and len(md["topics_with_message_count"]) == len(TOPICS) + 1

    a, b = _summary(lib / "bag_0.mcap"), _summary(lean / "bag_0.mcap")
    assert a["statistics"][5] > 30, "the recording must span many chunks"
    full = [c for c in a["chunks"] if c[3] >= CHUNK_BYTES]
    assert len(full) > 20, "most chunks must close at the chunk size, not at a flush"
    for key in a:
        assert a[key] == b[key], key
    assert len(b["messages"]) == md["message_count"]
    assert _records(lib / "bag_0.mcap") == _records(lean / "bag_0.mcap")
    ra, rb = _rosbags(lib), _rosbags(lean)
    for what, x, y in zip(("connections", "messages", "counts and times", "mcap messages", "mcap connections"),
                          ra, rb):
        assert x == y, what
    oa, ob = _ours(lib), _ours(lean)
    assert oa[0] == ob[0] and oa[1] == ob[1]
    assert len(ob[1]) == md["message_count"]


def test_lean_writer_indexes_and_summary_crc_point_where_they_say(tmp_path):
    """Each chunk index points at its chunk and at one MessageIndex per channel, whose
    entries are the log times and in-chunk offsets of that channel's Message records; the
    Footer's CRC is that of the summary."""
    from mcap.reader import make_reader
    from mcap.records import Chunk, MessageIndex
    from mcap.data_stream import ReadDataStream

    bag = tmp_path / "bag"
    _record(bag, "zstd")
    path = bag / "bag_0.mcap"
    data = path.read_bytes()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    import io

    import zstandard

    seen = 0
    for ci in summary.chunk_indexes:
        assert data[ci.chunk_start_offset] == 0x06
        assert int.from_bytes(data[ci.chunk_start_offset + 1:ci.chunk_start_offset + 9], "little") + 9 == ci.chunk_length
        chunk = Chunk.read(ReadDataStream(io.BytesIO(data[ci.chunk_start_offset + 9:ci.chunk_start_offset + ci.chunk_length])))
        raw = zstandard.ZstdDecompressor().decompress(chunk.data)
        assert len(raw) == chunk.uncompressed_size and zlib.crc32(raw) == chunk.uncompressed_crc
        messages = {}
        pos = 0
        while pos < len(raw):
            op, length = raw[pos], int.from_bytes(raw[pos + 1:pos + 9], "little")
            if op == 0x05:
                cid, _seq, log = struct.unpack_from("<HIQ", raw, pos + 9)
                messages.setdefault(cid, []).append((log, pos))
            pos += 9 + length
        assert sorted(ci.message_index_offsets) == sorted(messages)
        assert ci.message_start_time == min(t for v in messages.values() for t, _ in v)
        assert ci.message_end_time == max(t for v in messages.values() for t, _ in v)
        for cid, offset in ci.message_index_offsets.items():
            assert data[offset] == 0x07
            length = int.from_bytes(data[offset + 1:offset + 9], "little")
            mi = MessageIndex.read(ReadDataStream(io.BytesIO(data[offset + 9:offset + 9 + length])))
            assert mi.channel_id == cid and mi.records == messages[cid]
            seen += len(mi.records)
    assert seen == summary.statistics.message_count
    footer_at = len(data) - 8 - 29
    assert data[footer_at] == 0x02
    start, offsets_start, crc = struct.unpack_from("<QQI", data, footer_at + 9)
    assert crc == zlib.crc32(data[footer_at:footer_at + 9 + 16], zlib.crc32(data[start:footer_at]))


def test_lean_writer_killed_then_repaired_as_the_library_writer(tmp_path, monkeypatch):
    """A copy taken mid-recording (after a flush, as a SIGKILL leaves the file) repairs to
    the same bag from either writer."""
    _both(tmp_path, monkeypatch, "zstd", kill=True)
    reps = [repair(tmp_path / name / "cut") for name in ("lib", "lean")]
    assert reps[0]["rewritten"] and reps[0]["message_count"] > 1000
    assert {k: v for k, v in reps[0].items() if k != "file"} == {k: v for k, v in reps[1].items() if k != "file"}

    def md(name):
        m = yaml.safe_load((tmp_path / name / "cut" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        m["custom_data"].pop("dualarm.repaired")
        return m

    assert md("lib") == md("lean")
    assert list(raw_messages(tmp_path / "lib" / "cut")) == list(raw_messages(tmp_path / "lean" / "cut"))


def test_run_all_repairs_the_bag_of_a_recorder_it_had_to_kill(tmp_path):
    """A recorder SIGKILLed at run_all's teardown (past its grace on a loaded machine) leaves
    its MCAP without a summary; run_all repairs it and says how many messages it kept."""
    from dualarm_ros.launch.children import recover_bag
    from dualarm_sim.recordings.container import has_summary

    full = _record(tmp_path / "full", "zstd", kill_copy=tmp_path / "killed")
    cut = tmp_path / "killed" / "killed_0.mcap"
    assert not has_summary(cut)
    line = recover_bag(tmp_path / "killed")
    kept = int(line.split(": ")[-1].split()[0])
    assert line.startswith("run_all: the recorder was killed before it closed its bag; repaired ")
    assert has_summary(cut) and 0 < kept < full["message_count"], (line, full["message_count"])
    assert recover_bag(tmp_path / "full").endswith("is complete")
    assert "repairing it failed" in recover_bag(tmp_path / "nothing")
