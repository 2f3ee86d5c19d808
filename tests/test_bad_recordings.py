"""Every bad recording gets one line: each command that reads a bag (analyze, compare,
replay, ``bag info``, ``bag play``, ``record --repair``) answers it with one line on stderr
that names the file and what is wrong, exits 2, and never shows a traceback.

Each case starts from a small, valid bag written by the project's own writer (which every
command reads: the control), then breaks one thing: the schema, a chunk, ``metadata.yaml``,
the files it lists, or the path itself. Every command takes a bag as a directory or as one
``.mcap`` file, the same way.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
import time

import pytest

from dualarm_sim.recordings import BagError, read_recording
from dualarm_sim.recordings.container import McapFile

PY = sys.executable
#: The topic a crafted schema is put on: one that analyze and replay both read.
EVIL = "/joint_commands"
T0 = 1_700_000_000_000_000_000


def _write(bag_dir, schemas=(), encoding="ros2msg"):
    """A closed bag: 20 /joint_states and one String, zstd chunks; plus a topic per
    ``(topic, type, schema text, cdr bytes)`` of ``schemas``, registered as they are given
    (schema ``encoding``)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from dualarm_ros.bag import BagWriter
    from dualarm_ros.runtime.cdr import encode

    w = BagWriter(bag_dir, compression="zstd", min_free_bytes=0)
    js = w.add_topic("/joint_states", "sensor_msgs/msg/JointState", [])
    for k in range(20):
        m = JointState(name=["arm1_joint1", "arm1_joint2"], position=[0.01 * k, -0.2], velocity=[1.0, 2.0])
        m.header.stamp.sec, m.header.stamp.nanosec = 1, k * 1_000_000
        w.write(js, encode(m), T0 + k * 1_000_000, T0 + k * 1_000_000, k + 1)
    s = w.add_topic("/note", "std_msgs/msg/String", [])
    w.write(s, encode(String(data="hi")), T0 + 30_000_000, T0 + 30_000_000, 1)
    for i, (topic, type_name, text, data) in enumerate(schemas):
        w.schemas[type_name] = w._w.register_schema(type_name, encoding, text.encode())
        cid = w.add_topic(topic, type_name, [])
        w.write(cid, data, T0 + 40_000_000 + i, T0 + 40_000_000 + i, 1)
    w.close()
    return bag_dir


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("good") / "bag")


def _copy(good, tmp_path):
    return shutil.copytree(good, tmp_path / "bag")


def _mcap(bag):
    return bag / "bag_0.mcap"


#: Offsets in a chunk record: opcode and length (9 bytes), start and end times, the
#: uncompressed size, its CRC (u32), the compression's name (u32 length, "zstd"), the
#: records' length (u64), then the compressed records.
CHUNK_CRC, ZSTD_NAME, CHUNK_DATA = 9 + 24, 9 + 32, 9 + 44


def _first_chunk(path) -> int:
    with McapFile(path) as f:
        return f.summary.chunk_indexes[0].chunk_start_offset


def _patch(path, offset: int, data: bytes) -> None:
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(data)


# --------------------------------------------------------------- each command
def _analyze(bag, out):
    from dualarm_ros.analyze import main
    return main([str(bag), "-o", str(out / "a"), "--no-figures", "--no-csv"])


def _compare(bag, out):
    from dualarm_ros.analyze import main
    return main([str(bag), str(bag), "-o", str(out / "c"), "--no-figures"])


def _replay(bag, out):
    from dualarm_sim.experiments.replay import main
    return main([str(bag), "-o", str(out / "r")])


def _info(bag, out):
    from dualarm_ros.bag.cli import main
    return main(["info", str(bag)])


def _verify(bag, out):
    from dualarm_ros.bag.cli import main
    return main(["info", "--verify", str(bag)])


class _RosStarted(Exception):
    """``bag play`` got past every check of the bag and would now start ROS."""


def _no_ros(args):
    raise _RosStarted


def _play(bag, out):
    """``bag play`` up to the point where it would start ROS: every check of the bag is before it."""
    from dualarm_ros.bag import play
    from dualarm_ros.bag.cli import build_parser

    args = build_parser().parse_args(["play", str(bag)])
    real, play._start_ros = play._start_ros, _no_ros
    try:
        return play.main(args)
    finally:
        play._start_ros = real


COMMANDS = {"analyze": _analyze, "compare": _compare, "replay": _replay, "info": _info, "verify": _verify,
            "play": _play}
#: What reads the summary only (info, play) cannot see a damaged chunk or message: --verify can.
READS_MESSAGES = ("analyze", "compare", "replay", "verify")


def _one_line(capsys, command, bag, tmp_path):
    rc = COMMANDS[command](bag, tmp_path)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("command", ["analyze", "compare", "info", "verify", "play"])
def test_the_good_bag_is_read_by_every_command(good, tmp_path, capsys, command):
    """The control: the unbroken bag passes (replay needs a graph's topics, so it is not here)."""
    if command == "play":
        with pytest.raises(_RosStarted):   # it got as far as starting ROS
            _play(good, tmp_path)
    else:
        assert COMMANDS[command](good, tmp_path) == 0, capsys.readouterr().err
    assert read_recording(good).of("/note")[0][3] == {"data": "hi"}


# ------------------------------------------------------------------ the schema
@pytest.mark.parametrize("command", ["analyze", "compare", "replay"])
def test_a_schema_of_a_foreign_encoding_is_one_line(tmp_path, capsys, command):
    bag = _write(tmp_path / "bag", [(EVIL, "evil/msg/T", "int32 a\n", b"\x00\x01\x00\x00\x07\x00\x00\x00")],
                 encoding="ros2idl")
    line = _one_line(capsys, command, bag, tmp_path)
    assert f"{_mcap(bag)}: topic {EVIL}: schema 'evil/msg/T' is 'ros2idl'" in line and "only ROS 2 messages" in line, line


@pytest.mark.parametrize("case, text, data, why", [
    ("undefined", "pkg/Missing m\n", b"\x00\x01\x00\x00\x00", "pkg/msg/Missing is used by evil/msg/T but not defined"),
    ("recursive", "evil/Node next\n" + "=" * 80 + "\nMSG: evil/Node\nevil/Node next\n", b"\x00\x01\x00\x00",
     "type evil/msg/Node contains itself (evil/msg/Node -> evil/msg/Node)"),
    ("not ros2msg", "float64[x] bad\n", b"\x00\x01\x00\x00", "is not a ros2msg field"),
])
@pytest.mark.parametrize("command", ["analyze", "replay"])
def test_a_crafted_schema_is_one_line(tmp_path, capsys, case, text, data, why, command):
    bag = _write(tmp_path / "bag", [(EVIL, "evil/msg/T", text, data)])
    line = _one_line(capsys, command, bag, tmp_path)
    assert str(_mcap(bag)) in line and f"topic {EVIL}" in line and why in line, line


@pytest.mark.parametrize("command", ["analyze", "replay"])
def test_a_sequence_of_2_to_the_32_field_less_values_is_refused_at_once(tmp_path, capsys, command):
    """rosidl gives a field-less type one byte, so the count is checked against the bytes left
    before any value is made: no 2^32 iterations, no 2^32-element list."""
    text = "evil/Empty[] items\n" + "=" * 80 + "\nMSG: evil/Empty\n"
    bag = _write(tmp_path / "bag", [(EVIL, "evil/msg/T", text, b"\x00\x01\x00\x00" + struct.pack("<I", 2**32 - 1))])
    t0 = time.perf_counter()
    line = _one_line(capsys, command, bag, tmp_path)
    assert time.perf_counter() - t0 < 5.0
    assert f"topic {EVIL}" in line and f"{2**32 - 1} x evil/msg/Empty needs {2**32 - 1} bytes" in line, line


# ------------------------------------------------------------------- a chunk
@pytest.mark.parametrize("command", READS_MESSAGES)
def test_a_chunk_the_decompressor_refuses_is_one_line(good, tmp_path, capsys, command):
    bag = _copy(good, tmp_path)
    at = _first_chunk(_mcap(bag))
    assert _mcap(bag).read_bytes()[at + ZSTD_NAME:at + ZSTD_NAME + 4] == b"zstd"
    _patch(_mcap(bag), at + CHUNK_DATA, b"\xde\xad\xbe\xef")  # the zstd frame's magic
    line = _one_line(capsys, command, bag, tmp_path)
    assert f"{_mcap(bag)}: the chunk at byte {at} (zstd)" in line and "--repair" not in line, line


@pytest.mark.parametrize("command", READS_MESSAGES)
def test_a_chunk_that_fails_its_crc_is_one_line(good, tmp_path, capsys, command):
    bag = _copy(good, tmp_path)
    at = _first_chunk(_mcap(bag))
    crc_at = at + CHUNK_CRC
    (crc,) = struct.unpack_from("<I", _mcap(bag).read_bytes(), crc_at)
    _patch(_mcap(bag), crc_at, struct.pack("<I", crc ^ 1))
    line = _one_line(capsys, command, bag, tmp_path)
    assert f"{_mcap(bag)}: the chunk at byte {at} fails its CRC" in line, line


def test_info_alone_reads_the_summary_and_verify_reads_every_chunk(good, tmp_path, capsys):
    bag = _copy(good, tmp_path)
    _patch(_mcap(bag), _first_chunk(_mcap(bag)) + CHUNK_DATA, b"\xde\xad\xbe\xef")
    assert _info(bag, tmp_path) == 0 and "Verified" not in capsys.readouterr().out
    assert _verify(good, tmp_path) == 0
    assert "Verified:          bag_0.mcap: 1 chunks, 21 messages, every CRC matches" in capsys.readouterr().out
    _one_line(capsys, "verify", bag, tmp_path)


# ----------------------------------------------------------- metadata.yaml
@pytest.mark.parametrize("text, why", [
    ("rosbag2_bagfile_information: {version: 9\n", "metadata.yaml is not YAML"),
    ("- a\n- list\n", "metadata.yaml is not rosbag2 metadata (no rosbag2_bagfile_information map)"),
    ("rosbag2_bagfile_information: [1, 2]\n", "metadata.yaml is not rosbag2 metadata (no rosbag2_bagfile_information"),
    (None, "metadata.yaml is not rosbag2 metadata: it has no message_count"),
    ("rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: bag_0.mcap\n",
     "metadata.yaml is not rosbag2 metadata: relative_file_paths is 'bag_0.mcap', not a list"),
    ("\xff\xfe", "metadata.yaml is not YAML"),
])
@pytest.mark.parametrize("command", COMMANDS)
def test_a_malformed_metadata_yaml_is_one_line(good, tmp_path, capsys, text, why, command):
    bag = _copy(good, tmp_path)
    meta = bag / "metadata.yaml"
    if text is None:   # a key dropped (bag/reader.py once raised KeyError here)
        meta.write_text("".join(line + "\n" for line in meta.read_text().splitlines()
                                if not line.startswith("  message_count:")))
    elif text == "\xff\xfe":
        meta.write_bytes(b"\xff\xfe\x00garbage")
    else:
        meta.write_text(text)
    line = _one_line(capsys, command, bag, tmp_path)
    assert str(bag) in line and why in line and "--repair" not in line, line


@pytest.mark.parametrize("name", ["/etc/hostname", "../outside.mcap", "sub/../../outside.mcap", "link.mcap"])
@pytest.mark.parametrize("command", COMMANDS)
def test_relative_file_paths_outside_the_bag_are_refused(good, tmp_path, capsys, name, command):
    bag = _copy(good, tmp_path)
    shutil.copy(_mcap(bag), tmp_path / "outside.mcap")   # a readable MCAP is there to be found
    (bag / "link.mcap").symlink_to(tmp_path / "outside.mcap")
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("- bag_0.mcap", f"- {name}"))
    assert f"- {name}" in meta.read_text()
    line = _one_line(capsys, command, bag, tmp_path)
    assert f"relative_file_paths holds {name!r}" in line and "refused" in line, line


# ------------------------------------------------------------------- paths
@pytest.mark.parametrize("command", [*COMMANDS, "repair"])
def test_a_missing_path_is_no_such_path_and_offers_no_repair(tmp_path, capsys, command):
    line = _one_line(capsys, command, tmp_path / "nope_bag", tmp_path) if command != "repair" else \
        _repair_line(capsys, tmp_path / "nope_bag")
    assert line.endswith(f"{tmp_path / 'nope_bag'}: no such path") and "--repair" not in line, line


@pytest.mark.parametrize("command", COMMANDS)
def test_a_file_that_is_not_mcap_is_named_and_offers_no_repair(tmp_path, capsys, command):
    readme = tmp_path / "README.md"
    readme.write_text("# not a bag\n")
    line = _one_line(capsys, command, readme, tmp_path)
    assert str(readme) in line and "--repair" not in line, line


@pytest.mark.parametrize("command", ["analyze", "info", "verify"])
def test_a_single_mcap_is_read_as_its_directory_is(good, tmp_path, capsys, command):
    assert COMMANDS[command](good, tmp_path / "dir") == 0
    from_dir = capsys.readouterr()
    assert COMMANDS[command](_mcap(good), tmp_path / "file") == 0
    from_file = capsys.readouterr()
    if command == "analyze":
        import json
        a, b = (json.loads((tmp_path / d / "a" / "summary.json").read_text()) for d in ("dir", "file"))
        assert {k: v for k, v in a.items() if k != "bag"} == {k: v for k, v in b.items() if k != "bag"}
    else:
        assert from_dir.out.split("Topic information")[1] == from_file.out.split("Topic information")[1]


@pytest.mark.parametrize("as_file", [False, True], ids=["directory", "mcap"])
@pytest.mark.parametrize("command", COMMANDS)
def test_only_an_mcap_without_a_summary_offers_repair(good, tmp_path, capsys, as_file, command):
    bag = _copy(good, tmp_path)
    (bag / "metadata.yaml").unlink()
    size = _mcap(bag).stat().st_size
    with open(_mcap(bag), "r+b") as f:
        f.truncate(size - 100)   # a recorder killed before its summary
    line = _one_line(capsys, command, _mcap(bag) if as_file else bag, tmp_path)
    assert f"{_mcap(bag)} ends without its MCAP summary" in line and "--repair" in line, line


@pytest.mark.parametrize("command", COMMANDS)
def test_a_listed_file_that_is_missing_is_named_and_offers_no_repair(good, tmp_path, capsys, command):
    bag = _copy(good, tmp_path)
    _mcap(bag).rename(bag / "renamed.mcap")
    line = _one_line(capsys, command, bag, tmp_path)
    assert f"{bag}: bag_0.mcap, listed in metadata.yaml, is missing (the directory holds renamed.mcap)" in line, line
    assert "--repair" not in line


# ------------------------------------------------------------------ --repair
def _repair_line(capsys, path):
    from dualarm_ros.record import main

    rc = main(["--repair", str(path)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, (rc, err)
    return err.strip()


@pytest.mark.parametrize("content", [b"", b"garbage, not MCAP\n" * 10, b"\x89MCAP0\r\n" + b"\x00" * 64],
                         ids=["empty", "garbage", "magic-only"])
@pytest.mark.parametrize("as_file", [False, True], ids=["directory", "file"])
def test_repair_refuses_what_is_not_mcap_and_leaves_it(tmp_path, capsys, content, as_file):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(content)
    line = _repair_line(capsys, bag / "bag_0.mcap" if as_file else bag)
    assert line.startswith(f"record: cannot repair {bag / 'bag_0.mcap'}") and "left as it is" in line, line
    assert (bag / "bag_0.mcap").read_bytes() == content and not (bag / "metadata.yaml").exists()


def test_repair_refuses_a_directory_without_an_mcap(tmp_path, capsys):
    line = _repair_line(capsys, tmp_path)
    assert line == f"record: cannot repair {tmp_path}: no .mcap file in it", line


# ------------------------------------------------------------- real processes
@pytest.mark.parametrize("argv", [
    ["dualarm_ros.analyze", "{bag}", "-o", "{out}"],
    ["dualarm_sim.experiments.replay", "{bag}", "-o", "{out}"],
    ["dualarm_ros.bag", "info", "--verify", "{bag}"],
    ["dualarm_ros.bag", "play", "{bag}"],
], ids=["analyze", "replay", "info", "play"])
def test_a_process_given_a_bad_bag_exits_2_with_one_line(good, tmp_path, argv):
    bag = _copy(good, tmp_path)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    cmd = [PY, "-m", *(a.format(bag=bag, out=tmp_path / "out") for a in argv)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert len(out.stderr.splitlines()) == 1 and "metadata.yaml is not YAML" in out.stderr, out.stderr


def test_every_reader_error_is_a_bag_error():
    from dualarm_sim.recordings import BadMetadata, BadSchema, CorruptBag, IncompleteBag, NoSuchBag, NotABag

    assert all(issubclass(c, BagError) for c in (BadMetadata, BadSchema, CorruptBag, IncompleteBag, NoSuchBag, NotABag))


# ------------------------------------------------------------------- fuzzing
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _reads_or_refuses(bag) -> None:
    """What every command does first: locate, metadata, every message decoded, every chunk
    verified; each either succeeds or raises a BagError (never another exception)."""
    from dualarm_sim.recordings import bag_metadata, locate, verify

    try:
        files = locate(bag)
        bag_metadata(files)
        read_recording(files)
        for f in files.files:
            verify(f)
    except BagError as err:
        assert "\n" not in str(err) and str(err), repr(err)


@FUZZ
@given(data=st.data())
def test_a_mutated_or_truncated_bag_is_read_or_refused_as_a_bag_error(good, tmp_path_factory, data):
    raw = _mcap(good).read_bytes()
    bag = shutil.copytree(good, tmp_path_factory.mktemp("fuzz") / "bag")
    edits = data.draw(st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(0, 255)), max_size=6))
    mutated = bytearray(raw)
    for at, value in edits:
        mutated[at] = value
    cut = data.draw(st.one_of(st.none(), st.integers(0, len(raw))))
    _mcap(bag).write_bytes(bytes(mutated[:cut]))
    t0 = time.perf_counter()
    _reads_or_refuses(bag)
    _reads_or_refuses(_mcap(bag))
    assert time.perf_counter() - t0 < 5.0


YAML_LEAF = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True),
                      st.text(max_size=12))
YAML_ANY = st.recursive(YAML_LEAF, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                          st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                        max_leaves=12)


@FUZZ
@given(data=st.data())
def test_a_mutated_metadata_yaml_is_read_or_refused_as_a_bag_error(good, tmp_path_factory, data):
    import yaml

    bag = shutil.copytree(good, tmp_path_factory.mktemp("fuzz") / "bag")
    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    info = doc["rosbag2_bagfile_information"]
    how = data.draw(st.sampled_from(["value", "drop", "text"]))
    if how == "value":
        key = data.draw(st.sampled_from(sorted(info)))
        info[key] = data.draw(YAML_ANY)
        meta.write_text(yaml.safe_dump(doc))
    elif how == "drop":
        info.pop(data.draw(st.sampled_from(sorted(info))))
        meta.write_text(yaml.safe_dump(doc))
    else:
        text = meta.read_text()
        at = data.draw(st.integers(0, len(text)))
        meta.write_text(text[:at] + data.draw(st.text(max_size=8)) + text[at + data.draw(st.integers(0, 8)):])
    _reads_or_refuses(bag)


FIELD_TYPES = st.sampled_from(["int32", "float64", "string", "uint8", "evil/A", "evil/B", "evil/Empty", "Missing"])


@FUZZ
@given(data=st.data())
def test_a_crafted_schema_and_message_decode_or_are_refused(data):
    """Random definitions over a few types that may refer to each other (so: recursive,
    undefined, empty), and random bytes for them: parsed and decoded, or a BadSchema."""
    from dualarm_sim.recordings import BadSchema
    from dualarm_sim.recordings.cdr import decode_cdr, parse_definitions

    def fields():
        return "".join(f"{data.draw(FIELD_TYPES)}{data.draw(st.sampled_from(['', '[]', '[2]', '[<=3]']))} f{i}\n"
                       for i in range(data.draw(st.integers(0, 3))))

    text = fields() + "".join("=" * 80 + f"\nMSG: evil/{name}\n" + (fields() if name != "Empty" else "")
                              for name in data.draw(st.lists(st.sampled_from(["A", "B", "Empty"]), unique=True)))
    raw = b"\x00\x01\x00\x00" + data.draw(st.binary(max_size=64))
    t0 = time.perf_counter()
    try:
        decode_cdr(parse_definitions("evil/msg/T", text), "evil/msg/T", raw)
    except BadSchema as err:
        assert "\n" not in str(err)
    assert time.perf_counter() - t0 < 1.0
