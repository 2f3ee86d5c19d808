"""The threat model's promises that can be checked without starting ROS: run_all warns about
SUBNET, once and before anything starts, and SECURITY.md covers every topic of the graph."""

import argparse
import pathlib
import re

import pytest

from dualarm_ros import run_all
from dualarm_ros.launch.command_line import SUBNET_WARNING

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_the_warning_is_given_for_subnet_only():
    text = run_all.discovery_warning(argparse.Namespace(discovery="subnet"))
    assert text == SUBNET_WARNING
    for words in ("--discovery subnet", "every host on the local network", "unencrypted", "unauthenticated",
                  "no DDS security", "SECURITY.md"):
        assert words in text
    assert run_all.discovery_warning(argparse.Namespace(discovery="localhost")) is None


@pytest.mark.parametrize("discovery, warned", [("subnet", True), ("localhost", False)])
def test_run_all_prints_it_once_to_stderr_before_anything_starts(capsys, discovery, warned):
    # A scenario that does not exist stops run_all before any child or rclpy starts.
    assert run_all.main(["--discovery", discovery, "--scenario", str(ROOT / "no_such_scenario.yaml")]) == 2
    out, err = capsys.readouterr()
    assert "not found" in err and "Traceback" not in err
    assert err.count(SUBNET_WARNING) == (1 if warned else 0)
    assert SUBNET_WARNING not in out


def test_security_md_covers_every_topic_and_the_readme_links_it():
    security = (ROOT / "SECURITY.md").read_text()
    topics = re.findall(r"\[`(/[^`]+)`\]", (ROOT / "msg_docs" / "README.md").read_text())
    assert "/joint_commands" in topics and len(topics) >= 10
    missing = [t for t in topics if f"`{t}`" not in security]
    assert missing == [], f"SECURITY.md does not list {missing}"
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Network safety", 1)[1].split("\n## ", 1)[0]
    assert "(SECURITY.md)" in section


def test_every_node_with_parameter_services_holds_use_sim_time():
    """A node the project creates either serves no parameters (start_parameter_services=False)
    or refuses a change of use_sim_time: through ScenarioParameters (plant, controller,
    reference, viz) or hold_use_sim_time (the others). The benchmarks of dualarm_ros/perf/
    (throw-away nodes of a measurement, not of the graph) are not held to it. Live: tests/test_fuzz_nodes.py::
    test_use_sim_time_cannot_change_once_a_node_runs."""
    import ast

    guards = ("ScenarioParameters(", "hold_use_sim_time(", "start_parameter_services=False")
    found, unguarded = [], []
    for path in sorted((ROOT / "dualarm_ros").rglob("*.py")):
        if path.parent.name == "perf":
            continue
        text = path.read_text()
        tree = ast.parse(text)
        for scope in ast.walk(tree):
            if not isinstance(scope, (ast.FunctionDef, ast.ClassDef)):
                continue
            makes = isinstance(scope, ast.ClassDef) and any(
                getattr(b, "id", getattr(b, "attr", None)) == "Node" for b in scope.bases)
            makes |= isinstance(scope, ast.FunctionDef) and any(
                isinstance(c, ast.Call) and getattr(c.func, "id", getattr(c.func, "attr", None)) in ("Node", "create_node")
                for c in ast.walk(scope))
            if makes:
                where = f"{path.relative_to(ROOT)}:{scope.name}"
                found.append(where)
                if not any(g in ast.get_source_segment(text, scope) for g in guards):
                    unguarded.append(where)
    assert len(found) >= 9, found  # plant, controller, reference, viz, recorder, monitor, collector, bridge, tools
    assert unguarded == [], f"nodes that let use_sim_time change at run time: {unguarded}"


# ------------------------------------------------ the loop's transport profile directory
@pytest.fixture
def tmpdir_env(tmp_path, monkeypatch):
    """``$TMPDIR`` (what tempfile.gettempdir() answers) is ``tmp_path``; the private directory's path."""
    import os
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path / f"dualarm-{os.getuid()}"


def test_the_profile_directory_is_made_private_and_the_profile_0600(tmpdir_env):
    import stat

    from dualarm_ros.runtime.transport import LOOPBACK_UDP_PROFILE, profile_file

    path = profile_file()
    assert path == tmpdir_env / "fastdds_loopback_udp.xml" and path.read_text() == LOOPBACK_UDP_PROFILE
    assert stat.S_IMODE(tmpdir_env.lstat().st_mode) == 0o700
    assert stat.S_IMODE(path.lstat().st_mode) == 0o600


@pytest.mark.parametrize("plant", ["open to others", "open to the group", "a symbolic link", "a file",
                                   "another user's"])
def test_a_profile_directory_another_user_could_change_is_refused(tmpdir_env, tmp_path, plant):
    """Whoever can write the directory could swap the loop's Fast DDS profile for their own."""
    import os

    from dualarm_ros.runtime.transport import TransportError, private_dir

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(mode=0o700)
    if plant == "a symbolic link":
        tmpdir_env.symlink_to(elsewhere)  # to a directory that would pass every check
    elif plant == "a file":
        tmpdir_env.write_text("")
    else:
        tmpdir_env.mkdir()
        tmpdir_env.chmod({"open to others": 0o703, "open to the group": 0o730}.get(plant, 0o700))
        if plant == "another user's":
            if os.getuid() != 0:
                pytest.skip("making a directory another user owns needs root")
            os.chown(tmpdir_env, 12345, 12345)
    with pytest.raises(TransportError) as err:
        private_dir()
    line = str(err.value)
    assert line.startswith(f"{tmpdir_env} is not a private directory of this user (owner uid ") and "\n" not in line
    want = {"open to others": "mode 703, a directory", "open to the group": "mode 730, a directory",
            "a symbolic link": "not a directory", "a file": "not a directory",
            "another user's": "owner uid 12345, mode 700, a directory"}[plant]
    assert want in line and line.endswith("remove it or set DUALARM_TRANSPORT=middleware"), line


def test_a_symbolic_link_in_place_of_the_profile_is_replaced_not_written_through(tmpdir_env, tmp_path):
    from dualarm_ros.runtime.transport import LOOPBACK_UDP_PROFILE, private_dir, profile_file

    target = tmp_path / "victim.txt"
    target.write_text("keep me\n")
    (private_dir() / "fastdds_loopback_udp.xml").symlink_to(target)
    path = profile_file()
    assert not path.is_symlink() and path.read_text() == LOOPBACK_UDP_PROFILE
    assert target.read_text() == "keep me\n"
