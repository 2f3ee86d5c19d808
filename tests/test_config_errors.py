"""Configuration errors through the real commands: one clear line, before anything starts.

``run_all`` checks the scenario, the ``--params-file``, every ``--set`` and the ``--record``
directory against the one schema before it starts a node: each error is one line on
stderr naming the parameter, its value and the allowed range (or the nearest valid names),
exit code 2, no traceback. A node started alone does the same. Whole numbers are taken for
float parameters (files, ``--set``/``-p``, live sets); a live set of an undeclared name is
refused naming it; a child that dies during start-up stops the run with its reason.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

PY = sys.executable
#: Generous: a config error needs no ROS discovery and returns in about a second; this
#: bound only keeps a regression (nodes started after all) from hanging the suite.
NO_START_TIMEOUT_S = 120


def _params_file(tmp_path, body: str):
    path = tmp_path / "params.yaml"
    path.write_text(textwrap.dedent(body))
    return path


def run_all(args, env, timeout=NO_START_TIMEOUT_S):
    return subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", "1", *args],
                          env=env, capture_output=True, text=True, timeout=timeout)


def assert_config_error(out, *expected: str, lines: int = 1):
    """Exit 2, ``lines`` lines on stderr holding ``expected``, no traceback, no node started."""
    err = out.stderr.strip().splitlines()
    assert out.returncode == 2, out.stderr + out.stdout
    assert "Traceback" not in out.stderr, out.stderr
    assert len(err) == lines, out.stderr
    for text in expected:
        assert text in out.stderr, out.stderr
    # run_all announces the graph after it has started the children: it never got there
    assert "ROS_DOMAIN_ID=" not in out.stdout, out.stdout


BAD_SETS = {
    "misspelt gain": (["--set", "controller.K_l=0.5"],
                      ["--set controller.K_l is not a parameter; did you mean controller.K_I"]),
    "missing '='": (["--set", "controller.k_d"], ["--set 'controller.k_d' has no '='", "NAME=VALUE"]),
    "out of range": (["--set", "controller.k_d=5000"],
                     ["controller.k_d = 5000 is out of range: allowed [0, 2000] N*s/m"]),
    "not a number": (["--set", "controller.k_d=fast"],
                     ["controller.k_d = 'fast' is not a number: allowed [0, 2000] N*s/m"]),
    "no such arm": (["--set", "arm3.base=[0, 0]"], ["arm3.base is not a parameter; did you mean arm2.base"]),
    "unknown scenario": (["--scenario", "nope"], ["scenario 'nope' not found", "bundled name: ", "paper"]),
}


@pytest.mark.parametrize("case", list(BAD_SETS))
def test_run_all_refuses_a_bad_setting_in_one_line(case, ros_env):
    args, expected = BAD_SETS[case]
    assert_config_error(run_all(args, ros_env), *expected)


def test_run_all_reports_every_bad_setting_one_line_each(ros_env):
    out = run_all(["--set", "controller.K_Iz=0.5", "--set", "sim.dt=1", "--set", "graph.hold_damping"], ros_env)
    assert_config_error(out, "controller.K_Iz is not a parameter; did you mean controller.K_I?",
                        "sim.dt = 1 is out of range: allowed [1e-06, 0.1] s", "'graph.hold_damping' has no '='",
                        lines=3)


def test_run_all_checks_the_params_file_before_starting(ros_env, tmp_path):
    path = _params_file(tmp_path, """\
        /**:
          ros__parameters:
            controller:
              K_Iz: 0.5
              k_d: "fast"
        """)
    out = run_all(["--params-file", str(path)], ros_env)
    assert_config_error(out, "controller.K_Iz is not a parameter; did you mean controller.K_I?",
                        "controller.k_d = 'fast' is not a number: allowed [0, 2000] N*s/m", lines=2)
    assert_config_error(run_all(["--params-file", str(tmp_path / "none.yaml")], ros_env), "does not exist")


def test_run_all_refuses_a_record_directory_it_cannot_use(ros_env, tmp_path):
    full = tmp_path / "bag"
    full.mkdir()
    (full / "bag_0.mcap").write_bytes(b"an earlier recording")
    assert_config_error(run_all(["--record", str(full)], ros_env), "--record", str(full), "not empty")
    assert (full / "bag_0.mcap").read_bytes() == b"an earlier recording"
    blocker = tmp_path / "a_file"
    blocker.write_text("")  # a bag directory below a file cannot be created, even by root
    assert_config_error(run_all(["--record", str(blocker / "bag")], ros_env), "--record", "cannot create")


@pytest.mark.ros
@pytest.mark.parametrize("how", ["-p", "params file"])
def test_a_node_started_alone_refuses_a_bad_parameter_in_one_line(how, ros_env, tmp_path):
    if how == "-p":
        ros_args = ["-p", "controller.K_Iz:=0.5"]
    else:
        ros_args = ["--params-file", str(_params_file(tmp_path, """\
            /**:
              ros__parameters:
                controller.K_Iz: 0.5
            """))]
    out = subprocess.run([PY, "-m", "dualarm_ros.nodes.plant", "--ros-args", *ros_args], env=ros_env,
                         capture_output=True, text=True, timeout=NO_START_TIMEOUT_S)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines() == ["[plant] controller.K_Iz is not a parameter; did you mean "
                                               "controller.K_I?"], out.stderr
    bad_value = subprocess.run([PY, "-m", "dualarm_ros.nodes.controller", "--ros-args", "-p", "controller.k_d:=abc"],
                               env=ros_env, capture_output=True, text=True, timeout=NO_START_TIMEOUT_S)
    assert bad_value.returncode == 2 and "Traceback" not in bad_value.stderr, bad_value.stderr
    assert bad_value.stderr.strip().splitlines() == [
        "[controller] controller.k_d = 'abc' is not a number: allowed [0, 2000] N*s/m"], bad_value.stderr


@pytest.mark.ros
@pytest.mark.parametrize("node, setting, line", [
    ("controller", "observers:=65", "observers = 65 is out of range: allowed [0, 64] subscribers"),
    ("plant", "epoch_ns:=-5", "epoch_ns = -5 is out of range: allowed [0, inf) ns (wall, since the Unix epoch)"),
    ("reference", "lockstep:=1", "lockstep = 1 is not a boolean: allowed true or false")])
def test_a_bad_run_parameter_is_refused_by_the_schema_in_one_line(node, setting, line, ros_env):
    """lockstep, epoch_ns and observers come from one schema (RunParams) on every node."""
    out = subprocess.run([PY, "-m", f"dualarm_ros.nodes.{node}", "--ros-args", "-p", setting], env=ros_env,
                         capture_output=True, text=True, timeout=NO_START_TIMEOUT_S)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert out.stderr.strip().splitlines() == [f"[{node}] {line}"], out.stderr


@pytest.mark.ros
def test_run_all_takes_whole_numbers_for_float_parameters(ros_env, tmp_path):
    """``--set controller.k_d=60`` and ``k_d: 60`` in a params file: the run completes."""
    path = _params_file(tmp_path, """\
        /**:
          ros__parameters:
            controller:
              K_I: 1
        """)
    out = run_all(["--set", "controller.k_d=60", "--params-file", str(path), "-o", str(tmp_path / "out")],
                  ros_env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "out" / "summary.json").read_text())
    assert f"run_all: outputs in {tmp_path / 'out'}" in out.stdout.strip().splitlines()[-1]


@pytest.mark.ros
def test_a_child_that_dies_during_start_up_stops_the_run_with_its_reason(ros_env, tmp_path):
    """The graph's process refuses a node parameter run_all does not type-check: run_all
    stops at once, naming the child, its exit code and the line it reported."""
    out = run_all(["--set", "lockstep=maybe", "-o", str(tmp_path / "out")], ros_env, timeout=600)
    assert out.returncode != 0
    assert "Traceback" not in out.stderr, out.stderr
    assert "exited with code 2 during start-up; it said:" in out.stderr, out.stderr
    assert "lockstep = 'maybe' is not a boolean" in out.stderr, out.stderr


@pytest.fixture
def controller_alone(ros_env, tmp_path):
    """A controller node started alone (wall clock), its stderr in a file, with whole
    numbers for float parameters on its command line and in its params file."""
    path = _params_file(tmp_path, """\
        /**:
          ros__parameters:
            controller:
              K_I: 1
        """)
    log = (tmp_path / "controller.log").open("w+")
    p = subprocess.Popen([PY, "-m", "dualarm_ros.nodes.controller", "--ros-args", "-p", "controller.k_d:=60",
                          "--params-file", str(path)], env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    try:
        yield p, tmp_path / "controller.log"
    finally:
        p.terminate()
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        log.close()


@pytest.mark.ros
def test_live_sets_take_whole_numbers_and_name_an_undeclared_parameter(controller_alone, ros_env, monkeypatch):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    proc, log = controller_alone
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("config_errors_probe", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        client = AsyncParameterClient(node, "/controller")
        assert client.wait_for_services(timeout_sec=120.0), "the controller's parameter services never came up"

        def call(future):
            ex.spin_until_future_complete(future, timeout_sec=60.0)
            assert future.done(), "no answer from the controller's parameter service"
            return future.result()

        got = call(client.get_parameters(["controller.k_d", "controller.K_I"])).values
        assert [(v.type, v.double_value) for v in got] == [(Parameter.Type.DOUBLE.value, 60.0),
                                                            (Parameter.Type.DOUBLE.value, 1.0)]
        whole = call(client.set_parameters([Parameter("controller.k_d", Parameter.Type.INTEGER, 61)])).results[0]
        assert whole.successful, whole.reason
        assert call(client.get_parameters(["controller.k_d"])).values[0].double_value == 61.0
        unknown = call(client.set_parameters([Parameter("controller.K_Iz", Parameter.Type.DOUBLE, 0.5)])).results[0]
        assert not unknown.successful
        assert unknown.reason == "controller.K_Iz is not a parameter of /controller; did you mean controller.K_I?"
        out_of_range = call(client.set_parameters([Parameter("controller.k_d", Parameter.Type.INTEGER, 5000)]))
        assert not out_of_range.results[0].successful
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert proc.poll() is None, log.read_text()
    # the accepted set is in the node's log with its old and new value
    from graph_wait import wait_until

    wait_until(lambda: "parameter controller.k_d set: 60.0 -> 61.0" in log.read_text(),
               "the controller logging the accepted set", timeout=60)
