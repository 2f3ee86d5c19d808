"""The threat model's promises that can be checked without starting ROS: run_all warns about
SUBNET, once and before anything starts, and SECURITY.md covers every topic of the graph."""

import argparse
import pathlib
import re

import pytest

from dualarm_ros import run_all

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_the_warning_is_given_for_subnet_only():
    text = run_all.discovery_warning(argparse.Namespace(discovery="subnet"))
    assert text == run_all.SUBNET_WARNING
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
    assert err.count(run_all.SUBNET_WARNING) == (1 if warned else 0)
    assert run_all.SUBNET_WARNING not in out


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
