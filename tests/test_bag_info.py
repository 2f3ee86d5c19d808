"""``python -m dualarm_ros.bag info``: what Jazzy's ``ros2 bag info`` prints, for our bags
and any rosbag2 MCAP bag; a killed or cut bag is one line naming ``record --repair``.

The layout is rosbag2 0.26's ``format_bag_meta_data`` (rosbag2_py/format_bag_metadata.cpp):
labels padded to column 19, sizes in binary units with one decimal, times as
``%b %e %Y %H:%M:%S.nnnnnnnnn (sec.nnnnnnnnn)`` in local time (``TZ=UTC`` here).
"""

import os
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
LABELS = ["Files:", "Bag size:", "Storage id:", "ROS Distro:", "Duration:", "Start:", "End:",
          "Messages:", "Topic information:"]
TOPIC = re.compile(r"^(?:Topic information: | {19})Topic: (\S+) \| Type: (\S+) \| Count: (\d+) \| "
                   r"Serialization Format: (\S+)$")


def run_info(*args, env=None, cwd=ROOT):
    """``python -m dualarm_ros.bag info ARGS`` in UTC: (returncode, stdout, stderr)."""
    env = dict(env or os.environ, TZ="UTC")
    p = subprocess.run([sys.executable, "-m", "dualarm_ros.bag", "info", *map(str, args)],
                       capture_output=True, text=True, timeout=120, env=env, cwd=cwd)
    return p.returncode, p.stdout, p.stderr


def topics_of(stdout: str) -> dict:
    """{topic: (type, count, format)} from the Topic information lines."""
    return {m[1]: (m[2], int(m[3]), m[4]) for m in map(TOPIC.match, stdout.splitlines()) if m}


def value(stdout: str, label: str) -> str:
    return next(line[19:] for line in stdout.splitlines() if line.startswith(label))


# --------------------------------------------------------------- a recorded bag
@pytest.fixture(scope="module")
def bag(tmp_path_factory, ros_domain_module):
    """A bag of the whole graph: 1 s on the sim clock, recorded by run_all."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_module), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    out = tmp_path_factory.mktemp("info")
    p = subprocess.run([sys.executable, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", "1",
                        "--record", str(out / "bag"), "-o", str(out / "run")],
                       capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    return out / "bag"


@pytest.mark.ros
def test_info_prints_the_rosbag2_layout_with_the_bags_counts(bag):
    from rosbags.rosbag2 import Reader

    rc, out, err = run_info(bag)
    assert rc == 0 and err == "", err
    lines = out.split("\n")
    assert lines[0] == "" and out.endswith("Service:           0\nService information: \n")
    assert [line[:19].rstrip() for line in lines[1:10]] == LABELS
    assert all(len(line) > 19 and line[18] == " " and line[19] != " " for line in lines[1:10])

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    in_yaml = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"], "cdr")
               for t in meta["topics_with_message_count"]}
    shown = topics_of(out)
    assert shown == in_yaml and len(shown) >= 10
    assert list(shown) == [t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]]
    assert int(value(out, "Messages:")) == meta["message_count"] == sum(c for _, c, _ in shown.values())
    assert value(out, "Files:") == "bag_0.mcap" and value(out, "Storage id:") == "mcap"

    # What rosbags reads from the MCAP itself: the same counts, first and last stamps.
    with Reader(bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {k: v[1] for k, v in shown.items()}
        counted, stamps = {}, []
        for conn, stamp, _ in reader.messages():
            counted[conn.topic] = counted.get(conn.topic, 0) + 1
            stamps.append(stamp)
    assert counted == {k: v[1] for k, v in shown.items() if v[1]}  # a topic with no message (/parameter_events may have none) is not iterated
    start, end = min(stamps), max(stamps)
    assert value(out, "Duration:") == f"{(end - start) // 10**9}.{(end - start) % 10**9:09d}s"
    assert value(out, "Start:").endswith(f"({start // 10**9}.{start % 10**9:09d})")
    assert value(out, "End:").endswith(f"({end // 10**9}.{end % 10**9:09d})")
    assert value(out, "Start:").startswith("Jan  1 1970 00:00:00.")  # sim clock: from 0, %e space-padded

    size = sum(p.stat().st_size for p in bag.iterdir())
    number, unit = value(out, "Bag size:").split()
    scale = {"KiB": 1024, "MiB": 1024**2}[unit]
    assert abs(float(number) - size / scale) <= 0.05 and re.fullmatch(r"\d+\.\d", number)


@pytest.mark.ros
def test_info_options_topic_names_qos_verbose_and_a_single_file(bag):
    rc, out, _ = run_info(bag)
    rc_t, names, _ = run_info(bag, "-t")
    assert rc_t == 0 and names.splitlines() == list(topics_of(out))

    rc_q, qos, _ = run_info(bag, "--qos")
    assert rc_q == 0
    lines = qos.splitlines()
    first = [i for i, line in enumerate(lines) if TOPIC.match(line)]
    assert all(lines[i + 1].startswith(" " * 21 + "Offered QoS: reliability ") for i in first)

    rc_v, verbose, _ = run_info(bag, "-v")
    assert rc_v == 0 and verbose == out  # no service recorded: -v adds nothing

    rc_f, one, _ = run_info(bag / "bag_0.mcap")  # a file is read from its summary, as rosbag2 does
    assert rc_f == 0 and topics_of(one) == topics_of(out)
    assert value(one, "Files:") == str(bag / "bag_0.mcap")
    assert value(one, "Messages:") == value(out, "Messages:")


@pytest.mark.ros
def test_a_bag_without_metadata_is_read_from_its_mcap_summary(bag, tmp_path):
    rc, out, _ = run_info(bag)
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    (copy / "metadata.yaml").unlink()
    rc2, out2, err2 = run_info(copy)
    assert rc2 == 0 and topics_of(out2) == topics_of(out)
    assert value(out2, "Messages:") == value(out, "Messages:")
    assert value(out2, "Duration:") == value(out, "Duration:")
    assert err2.splitlines() == [f"info: {copy} has no metadata.yaml; read the MCAP summary instead"]

    (copy / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9\n")
    rc3, out3, err3 = run_info(copy)  # a malformed metadata.yaml is refused, not guessed around
    assert (rc3, out3) == (2, "")
    assert len(err3.splitlines()) == 1 and f"{copy / 'metadata.yaml'} is not YAML" in err3, err3


@pytest.mark.ros
@pytest.mark.parametrize("keep_metadata", [False, True], ids=["killed", "cut-copy"])
def test_a_cut_bag_is_one_line_naming_repair_and_exit_2(bag, tmp_path, keep_metadata):
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    if not keep_metadata:
        (copy / "metadata.yaml").unlink()
    mcap = copy / "bag_0.mcap"
    os.truncate(mcap, mcap.stat().st_size // 2)  # what a SIGKILL leaves: no summary, no footer
    rc, out, err = run_info(copy)
    assert (rc, out) == (2, "")
    assert len(err.splitlines()) == 1, err
    assert err.startswith("info: ") and f"{mcap} ends without its MCAP summary" in err
    assert f"python -m dualarm_ros.record --repair {copy}" in err
    assert "metadata.yaml" not in err  # with or without it, what is wrong is the cut MCAP

    # and the advice works: after the repair, info reads the salvaged part
    subprocess.run([sys.executable, "-m", "dualarm_ros.record", "--repair", str(copy)], check=True,
                   capture_output=True, timeout=300, cwd=ROOT)
    rc2, out2, _ = run_info(copy)
    assert rc2 == 0 and 0 < int(value(out2, "Messages:")) < int(value(run_info(bag)[1], "Messages:"))


# ------------------------------------------------------ any rosbag2 MCAP bag
def _cdr_string(s: str) -> bytes:
    raw = s.encode() + b"\0"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(raw)) + raw


def _service_event(kind: int, gid: bytes, seq: int) -> bytes:
    """The start of a service ``_Event`` in CDR: ServiceEventInfo (the rest is not read)."""
    body = bytes([kind]) + b"\0" * 3 + struct.pack("<iI", 5, 6) + gid + b"\0" * 4 + struct.pack("<q", seq)
    return b"\x00\x01\x00\x00" + body + struct.pack("<II", 0, 0)


def write_foreign_mcap(path: Path, with_summary: bool = True) -> None:
    """An MCAP as another rosbag2 writer may leave it: a string topic and a service's events."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.add_metadata("rosbag2", {"serialized_metadata": "", "ROS_DISTRO": "humble"})
        s = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        e = w.register_schema("example_interfaces/srv/AddTwoInts_Event", "ros2msg", b"")
        chat = w.register_channel("/chatter", "cdr", s, {"offered_qos_profiles": ""})
        srv = w.register_channel("/add/_service_event", "cdr", e, {})
        for k in range(5):
            w.add_message(chat, 1_700_000_000_000_000_000 + k * 250_000_000, _cdr_string(f"hi {k}"),
                          1_700_000_000_000_000_000 + k * 250_000_000, k)
        a, b = bytes(range(16)), bytes(range(1, 17))  # two clients, each with its own sequence
        events = [(0, a, 1), (1, a, 1), (2, a, 1), (3, a, 1), (0, a, 2), (0, b, 1)]
        for t, (kind, gid, seq) in enumerate(events):
            w.add_message(srv, 1_700_000_000_100_000_000 + t, _service_event(kind, gid, seq),
                          1_700_000_000_100_000_000 + t, t)
        if with_summary:
            w.finish()


def test_a_foreign_mcap_with_a_service(tmp_path):
    d = tmp_path / "talker"
    d.mkdir()
    write_foreign_mcap(d / "talker_0.mcap")
    rc, out, err = run_info(d)
    assert rc == 0, err
    size = (d / "talker_0.mcap").stat().st_size
    assert out == (
        "\n"
        "Files:             talker_0.mcap\n"
        f"Bag size:          {f'{size} B' if size < 1024 else f'{size / 1024:.1f} KiB'}\n"
        "Storage id:        mcap\n"
        "ROS Distro:        humble\n"
        "Duration:          1.000000000s\n"
        "Start:             Nov 14 2023 22:13:20.000000000 (1700000000.000000000)\n"
        "End:               Nov 14 2023 22:13:21.000000000 (1700000001.000000000)\n"
        "Messages:          5\n"
        "Topic information: Topic: /chatter | Type: std_msgs/msg/String | Count: 5 | Serialization Format: cdr\n"
        "Service:           1\n"
        "Service information: Service: /add | Type: example_interfaces/srv/AddTwoInts | Event Count: 6 | "
        "Serialization Format: cdr\n"
        "\n")
    rc_v, verbose, _ = run_info(d, "-v")
    assert rc_v == 0 and verbose.endswith(
        "Service:           1\n"
        "Service information: Service: /add | Type: example_interfaces/srv/AddTwoInts | Request Count: 3 | "
        "Response Count: 1 | Serialization Format: cdr\n\n")
    assert run_info(d, "-t")[1] == "/chatter\n"


@pytest.mark.parametrize("make, message", [
    (lambda d: None, ": no such path"),
    (lambda d: d.mkdir(), "has no metadata.yaml and no .mcap file: not a bag"),
    (lambda d: (d.mkdir(), write_foreign_mcap(d / "x_0.mcap", with_summary=False)),
     "ends without its MCAP summary"),
    (lambda d: d.write_text("not a bag"), "not an MCAP file"),
], ids=["missing", "empty-dir", "no-summary", "text-file"])
def test_what_is_not_a_bag_is_one_line_and_exit_2(tmp_path, make, message):
    d = tmp_path / "b"
    make(d)
    rc, out, err = run_info(d)
    assert (rc, out) == (2, "") and len(err.splitlines()) == 1 and message in err, err
    assert str(d) in err


def test_help_has_the_verbs_defaults_and_examples():
    top = subprocess.run([sys.executable, "-m", "dualarm_ros.bag", "--help"], capture_output=True,
                         text=True, timeout=60, cwd=ROOT)
    assert top.returncode == 0 and "info" in top.stdout
    assert "Examples:\n  dualarm-bag info out/bag" in top.stdout
    rc, out, _ = run_info("--help")
    text = " ".join(out.split())
    assert rc == 0 and "(default: detected)" in text and "--qos" in text and "--topic-name" in text
    assert "Examples: dualarm-bag info out/bag" in text
    bad = subprocess.run([sys.executable, "-m", "dualarm_ros.bag", "frobnicate"], capture_output=True,
                         text=True, timeout=60, cwd=ROOT)
    assert bad.returncode == 2 and "invalid choice: 'frobnicate'" in bad.stderr
