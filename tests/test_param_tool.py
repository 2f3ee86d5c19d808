"""``python -m dualarm_ros.param``: ros2param's verbs on real nodes over DDS, each test on its
own ROS_DOMAIN_ID with loopback-only discovery (fixture ``ros_env``).

A live set reaches the node (``get`` returns it), the recorder's bag (``/parameter_events``,
read back with ``rosbags`` and ``mcap-ros2-support``) and ``analyze``'s report, with its time.
"""

import json
import os
import signal
import subprocess
import sys

import pytest
import yaml
from graph_wait import Launched, wait_until
from graph_wait import run_all as launch

PY = sys.executable
#: Generous: the first call waits for DDS discovery of the node, on a loaded CI machine.
WAIT = ["--timeout", "120"]


def param(env, *args, timeout=300):
    return subprocess.run([PY, "-m", "dualarm_ros.param", *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_help_shows_defaults_and_examples_and_usage_errors_exit_2():
    top = subprocess.run([PY, "-m", "dualarm_ros.param", "--help"], capture_output=True, text=True, timeout=60)
    assert top.returncode == 0 and "Examples:" in top.stdout
    assert top.stdout.rstrip().endswith("dualarm-param dump /controller > controller.yaml")
    for verb in ("list", "get", "set", "describe", "dump"):
        out = subprocess.run([PY, "-m", "dualarm_ros.param", verb, "--help"], capture_output=True, text=True,
                             timeout=60)
        text = " ".join(out.stdout.split())         # the help without its line wrapping
        assert out.returncode == 0 and "Examples:" in text and "(default: 5.0)" in text, verb
    missing = subprocess.run([PY, "-m", "dualarm_ros.param", "set", "/controller", "controller.K_I"],
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "VALUE" in missing.stderr and "Traceback" not in missing.stderr


class Node(Launched):
    """A project node started alone, stopped with SIGINT."""

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.kill()


@pytest.mark.ros
def test_verbs_on_a_running_reference_node(ros_env, tmp_path):
    """list/get/describe print ros2param's shapes; a refused or misspelt set exits 1 with
    the reason; an absent node exits 2; dump is a params file the node starts from."""
    ref = Node(["-m", "dualarm_ros.nodes.reference", "--ros-args", "-p", "scenario:=paper"], ros_env)
    try:
        out = param(ros_env, "list", "reference", *WAIT)          # without the leading slash
        assert out.returncode == 0, out.stderr
        lines = out.stdout.splitlines()
        assert "  controller.K_I" in lines and "  sim.dt" in lines and lines == sorted(lines)
        assert all(line.startswith("  ") for line in lines)       # ros2param: no header for one node
        every = param(ros_env, "list", "--param-type", "--filter", r"controller\.K_")
        assert every.returncode == 0, every.stderr
        assert "/reference:" in every.stdout.splitlines() and "  controller.K_I (type: double)" in every.stdout

        got = param(ros_env, "get", "/reference", "controller.K_I", *WAIT)
        assert (got.returncode, got.stdout) == (0, "Double value is: 5.0\n"), got.stderr
        assert param(ros_env, "get", "reference", "arm2.base", *WAIT).stdout == "Double values are: [1.6, 0.0]\n"

        desc = param(ros_env, "describe", "reference", "controller.K_I", *WAIT)
        assert desc.returncode == 0, desc.stderr
        d = desc.stdout.splitlines()
        assert d[:2] == ["Parameter name: controller.K_I", "  Type: double"]
        assert "  Constraints:" in d and "    Read only: true" in d
        assert "    Min value: 0.0" in d and "    Max value: 100.0" in d

        refused = param(ros_env, "set", "reference", "controller.K_I", "0.6", *WAIT)
        assert refused.returncode == 1 and refused.stdout == ""
        assert refused.stderr.startswith("set: Setting parameter failed: ") and "read-only" in refused.stderr
        assert len(refused.stderr.splitlines()) == 1
        typo = param(ros_env, "set", "reference", "controller.K_l", "0.6", *WAIT)
        assert typo.returncode == 1 and "'controller.K_l' is not declared by /reference" in typo.stderr
        assert "nearest: controller.K_I" in typo.stderr and len(typo.stderr.splitlines()) == 1
        absent = param(ros_env, "get", "/no_such_node", "x", "--timeout", "1")
        assert absent.returncode == 2 and "node /no_such_node not found" in absent.stderr, absent.stderr
        # It names what it saw (what discovery found within the second: on a loaded machine
        # that may be nothing yet, so the list itself is not asserted).
        assert "nodes seen: " in absent.stderr and "Traceback" not in absent.stderr

        dump = param(ros_env, "dump", "reference", *WAIT)
        assert dump.returncode == 0, dump.stderr
        tree = yaml.safe_load(dump.stdout)
        assert list(tree) == ["/reference"]
        params = tree["/reference"]["ros__parameters"]
        assert params["controller"]["K_I"] == 5.0 and params["arm2"]["base"] == [1.6, 0.0]
        assert params["scenario"] == "paper"
    finally:
        ref.stop()

    # the dump, with one value changed, is what a node starts from
    params["controller"]["K_I"] = 0.7
    path = tmp_path / "reference.yaml"
    path.write_text(yaml.safe_dump(tree))
    again = Node(["-m", "dualarm_ros.nodes.reference", "--ros-args", "--params-file", str(path)], ros_env)
    try:
        got = param(ros_env, "get", "reference", "controller.K_I", *WAIT)
        assert (got.returncode, got.stdout) == (0, "Double value is: 0.7\n"), got.stderr + again.text()[-2000:]
    finally:
        again.stop()


@pytest.mark.ros
def test_a_refused_live_set_gives_the_schemas_range_and_units(ros_env):
    """A live set out of the schema's range is refused with the schema's own line (name,
    value, allowed range, units), not rclpy's "out of range Min: ..., Max: ..."; the
    value stays, and an accepted set still goes through."""
    ctrl = Node(["-m", "dualarm_ros.nodes.controller", "--ros-args", "-p", "scenario:=paper"], ros_env)
    try:
        bad = param(ros_env, "set", "controller", "controller.K_I", "-3.0", *WAIT)
        assert bad.returncode == 1, bad.stderr + ctrl.text()[-2000:]
        assert "controller.K_I = -3.0 is out of range: allowed [0, 100] 1" in bad.stderr, bad.stderr
        assert "Min:" not in bad.stderr and len(bad.stderr.splitlines()) == 1, bad.stderr
        slow = param(ros_env, "set", "controller", "controller.k_d", "-1", *WAIT)
        assert slow.returncode == 1, slow.stderr
        assert "controller.k_d = -1.0 is out of range: allowed [0, 2000] N*s/m" in slow.stderr, slow.stderr
        got = param(ros_env, "get", "controller", "controller.K_I", *WAIT)
        assert got.stdout == "Double value is: 5.0\n", got.stderr
        ok = param(ros_env, "set", "controller", "controller.K_I", "0.6", *WAIT)
        assert (ok.returncode, ok.stdout) == (0, "Set parameter successful\n"), ok.stderr
    finally:
        ctrl.stop()


@pytest.mark.ros
@pytest.mark.slow
def test_live_set_reaches_the_node_the_bag_and_analyze(ros_env, tmp_path):
    """A set during a recorded sim-clock run: get returns it, the bag's /parameter_events
    holds it (read by rosbags and by mcap_ros2) and analyze lists it with its plant time."""
    bag = tmp_path / "bag"
    ra = launch(["--clock", "sim", "--duration", "600", "--record", str(bag), "--output", str(tmp_path / "run")],
                ros_env, start_new_session=True)
    try:
        before = ra.wait_plant_time(1.0)
        out = param(ros_env, "set", "/controller", "controller.K_I", "0.6", *WAIT)
        assert (out.returncode, out.stdout) == (0, "Set parameter successful\n"), out.stderr
        whole = param(ros_env, "set", "controller", "controller.k_d", "60", *WAIT)  # a whole number for a double
        assert whole.returncode == 0, whole.stderr
        got = param(ros_env, "get", "controller", "controller.K_I", *WAIT)
        assert got.stdout == "Double value is: 0.6\n", got.stderr
        bad = param(ros_env, "set", "controller", "controller.K_I", "500", *WAIT)
        assert bad.returncode == 1 and "Setting parameter failed" in bad.stderr, bad.stderr
        seen = len(ra.lines)
        wait_until(lambda: any(l.startswith("t = ") for l in ra.lines[seen:]), "a progress line after the sets")
        os.killpg(ra.pid, signal.SIGINT)
        ra.finish(180)
    finally:
        if ra.proc.poll() is None:
            os.killpg(ra.pid, signal.SIGKILL)
            ra.proc.wait()

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    changes = []
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic == "/parameter_events"]
        assert [c.msgtype for c in conns] == ["rcl_interfaces/msg/ParameterEvent"]
        for c, _t, raw in r.messages(connections=conns):
            m = store.deserialize_cdr(raw, c.msgtype)
            changes += [(m.node, p.name, p.value.double_value) for p in m.changed_parameters]
    assert changes == [("/controller", "controller.K_I", 0.6), ("/controller", "controller.k_d", 60.0)]

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap = next(bag.glob("*.mcap"))
    with open(mcap, "rb") as f:
        decoded = [dec for _s, _c, _m, dec in make_reader(f, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages(topics=["/parameter_events"])]
    assert [p.name for d in decoded for p in d.changed_parameters] == ["controller.K_I", "controller.k_d"]

    report = subprocess.run([PY, "-m", "dualarm_ros.analyze", str(bag), "-o", str(tmp_path / "an"),
                             "--no-figures", "--no-csv"], capture_output=True, text=True, timeout=600)
    assert report.returncode == 0, report.stderr[-3000:]
    lines = report.stdout.splitlines()
    assert "analyze: 2 parameter changes:" in lines
    k_i = next(line for line in lines if "controller.K_I" in line)
    assert k_i.endswith("(plant time): /controller controller.K_I = 0.6"), k_i
    assert float(k_i.split()[2]) >= before                   # set after the plant reached `before`
    assert lines[-1] == f"analyze: outputs in {(tmp_path / 'an').resolve()}"
    summary = json.loads((tmp_path / "an" / "summary.json").read_text())
    assert summary["dt_s"] == 0.001 and summary["dt_source"] == "/joint_states stamps"
    assert [(c["node"], c["name"], c["value"], c["time_base"]) for c in summary["parameter_changes"]] == [
        ("/controller", "controller.K_I", 0.6, "plant"), ("/controller", "controller.k_d", 60.0, "plant")]
    assert "controller.K_I = 0.6" in (tmp_path / "an" / "summary.md").read_text()

    old = subprocess.run([PY, "-m", "dualarm_ros.analyze", str(bag), "--out", str(tmp_path / "old"),
                          "--no-figures", "--no-csv", "--dt", "0.001"], capture_output=True, text=True, timeout=600)
    assert old.returncode == 0 and "--out is deprecated" in old.stderr, old.stderr[-3000:]
    assert json.loads((tmp_path / "old" / "summary.json").read_text())["dt_source"] == "--dt"
