"""Type names that data chooses (bag schemas, types advertised on DDS) never choose an import.

``runtime/messages.get_message`` resolves ``pkg/msg/Name`` only for a package in the ament
index of the ROS prefix, imported from that prefix. Each test plants a package in the
directory a command runs in (on ``sys.path`` under ``python -m`` and ``python -c``) whose
import writes a marker file: the marker must never appear, and every caller (bag play,
the Foxglove bridge, the topic tool) answers with one line, not a traceback; analyze
decodes by the definitions the bag stores and resolves no type at all.
"""

import subprocess
import sys
import textwrap

import pytest

from dualarm_ros.runtime.messages import MessageTypeError, get_message, interface_packages

PY = sys.executable
MARKER = "imported.txt"


def plant(directory, package: str, *names: str) -> None:
    """``directory/package``: a package whose import (and that of its ``msg``) writes MARKER."""
    pkg = directory / package
    pkg.mkdir()
    write = f"open({str(directory / MARKER)!r}, 'a').write(__name__ + '\\n')\n"
    (pkg / "__init__.py").write_text(write)
    (pkg / "msg.py").write_text(write + "".join(
        f"class {n}:\n    @staticmethod\n    def get_fields_and_field_types():\n        return {{}}\n"
        for n in names))


def evil_bag(path, extra_ok: bool = False):
    """A closed bag with topic /evil of type ``evilpkg/msg/X`` (and /ok, std_msgs/msg/String)."""
    from dualarm_ros.bag import BagWriter

    w = BagWriter(path, min_free_bytes=0)
    w.schemas["evilpkg/msg/X"] = w._w.register_schema("evilpkg/msg/X", "ros2msg", b"int32 a\n")
    evil = w.add_topic("/evil", "evilpkg/msg/X", [])
    w.write(evil, b"\x00\x01\x00\x00\x07\x00\x00\x00", 1_000, 1_000, 1)
    if extra_ok:
        ok = w.add_topic("/ok", "std_msgs/msg/String", [])
        w.write(ok, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 2_000, 2_000, 1)
    w.close()
    return path


@pytest.mark.parametrize("name, why", [
    ("os/msg/X", "os is not an installed ROS interface package"),
    ("evilpkg/msg/X", "evilpkg is not an installed ROS interface package"),
    ("sensor_msgs/msg/../../os", "not of the form pkg/msg/Name"),
    ("../sensor_msgs/msg/JointState", "not of the form pkg/msg/Name"),
    ("sensor_msgs/srv/JointState", "not of the form pkg/msg/Name"),
    ("sensor_msgs.msg/msg/JointState", "not of the form pkg/msg/Name"),
    ("Sensor_msgs/msg/JointState", "not of the form pkg/msg/Name"),
    ("sensor_msgs/msg/joint_state", "not of the form pkg/msg/Name"),
    ("sensor_msgs/msg/JointState/", "not of the form pkg/msg/Name"),
    ("", "not of the form pkg/msg/Name"),
    ("sensor_msgs/msg/NoSuchThing", "package sensor_msgs has no message NoSuchThing"),
])
def test_a_refused_name_gets_one_line_naming_it_and_why(name, why):
    with pytest.raises(MessageTypeError) as err:
        get_message(name)
    text = str(err.value)
    assert text.startswith(f"message type {name!r} refused: ") and why in text and "\n" not in text


def test_the_index_lists_the_installed_interface_packages_only():
    packages = interface_packages()
    assert {"sensor_msgs", "geometry_msgs", "trajectory_msgs", "rosgraph_msgs", "std_msgs"} <= set(packages)
    assert not {"os", "sys", "json", "dualarm_ros", "rclpy", "numpy"} & set(packages)
    assert get_message("trajectory_msgs/msg/JointTrajectory").__module__.startswith("trajectory_msgs.msg")


def test_a_package_planted_in_the_working_directory_is_never_imported(tmp_path):
    """A shadowing ``std_msgs`` (an indexed name) and a package of a name of its own."""
    plant(tmp_path, "std_msgs", "String")
    plant(tmp_path, "evilpkg", "X")
    script = textwrap.dedent("""
        from dualarm_ros.runtime.messages import MessageTypeError, get_message
        for name in ("std_msgs/msg/String", "evilpkg/msg/X", "std_msgs/String"):
            try:
                get_message(name)
                print("resolved", name)
            except MessageTypeError as err:
                print(err)
        """)
    out = subprocess.run([PY, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 3 and not any(line.startswith("resolved") for line in lines), out.stdout
    assert "Python would import std_msgs from outside" in lines[0] and "std_msgs/String" in lines[2]
    assert "evilpkg is not an installed ROS interface package" in lines[1]
    assert not (tmp_path / MARKER).exists(), (tmp_path / MARKER).read_text()


def test_bag_play_refuses_a_bag_of_unknown_types_in_one_line_without_importing(ros_env, tmp_path):
    plant(tmp_path, "evilpkg", "X")
    bag = evil_bag(tmp_path / "bag")
    out = subprocess.run([PY, "-m", "dualarm_ros.bag.play", str(bag)], cwd=tmp_path, env=ros_env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    assert out.stderr.splitlines() == [
        "play: /evil not played: message type 'evilpkg/msg/X' refused: evilpkg is not an installed ROS "
        "interface package" + out.stderr.splitlines()[0].split("interface package", 1)[1],
        f"play: {bag}: no topic to play: no recorded type is an installed ROS message"], out.stderr
    assert not (tmp_path / MARKER).exists()


@pytest.mark.ros
def test_bag_play_plays_the_other_topics_and_names_the_refused_one(ros_env, tmp_path):
    plant(tmp_path, "evilpkg", "X")
    bag = evil_bag(tmp_path / "bag", extra_ok=True)
    out = subprocess.run([PY, "-m", "dualarm_ros.bag.play", str(bag), "--progress-rate", "0"], cwd=tmp_path,
                         env=ros_env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert [line for line in out.stderr.splitlines() if line.strip()] == [
        line for line in out.stderr.splitlines() if line.startswith("play: /evil not played: ")], out.stderr
    assert "1 messages on 1 topics" in out.stdout and out.stdout.splitlines()[-1].startswith("play: 1 messages in ")
    assert not (tmp_path / MARKER).exists()


def test_analyze_decodes_a_foreign_type_by_its_stored_definition_and_imports_nothing(tmp_path, monkeypatch):
    """The library's reader decodes every topic by the ``ros2msg`` text the bag stores: a
    type named by the data is never looked up, so nothing it names is imported."""
    from dualarm_sim.recordings import read_recording

    plant(tmp_path, "evilpkg", "X")
    monkeypatch.syspath_prepend(str(tmp_path))  # as the working directory is under python -m
    rec = read_recording(evil_bag(tmp_path / "bag", extra_ok=True))
    assert rec.of("/ok")[0][3] == {"data": "hi"} and rec.of("/evil")[0][3] == {"a": 7}
    assert not (tmp_path / MARKER).exists()


def test_the_foxglove_bridge_serves_no_channel_for_a_shadowed_type(tmp_path):
    """A publisher that advertises std_msgs/msg/String while ``std_msgs`` is planted in the
    bridge's working directory: one line, no channel, nothing imported."""
    pytest.importorskip("foxglove")
    plant(tmp_path, "std_msgs", "String")
    script = textwrap.dedent("""
        from dualarm_ros.foxglove.bridge import Bridge
        b = Bridge(None, None, False)
        b._advertise("/chatter", "std_msgs/msg/String")
        b._advertise("/chatter", "std_msgs/msg/String")
        print(sorted(b.topics))
        """)
    out = subprocess.run([PY, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "[]\n"
    assert out.stderr.splitlines() == [line for line in out.stderr.splitlines() if line.startswith(
        "foxglove: /chatter not served: message type 'std_msgs/msg/String' refused: Python would import")]
    assert len(out.stderr.splitlines()) == 1, out.stderr
    assert not (tmp_path / MARKER).exists()


def test_the_topic_tool_refuses_a_type_outside_the_index_in_one_line(ros_env, tmp_path):
    plant(tmp_path, "evilpkg", "X")
    out = subprocess.run([PY, "-m", "dualarm_ros.topic", "echo", "/x", "evilpkg/msg/X", "--once"], cwd=tmp_path,
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and "message type 'evilpkg/msg/X' refused: evilpkg is not" in lines[0], out.stderr
    assert not (tmp_path / MARKER).exists()
