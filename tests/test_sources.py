"""One source at a time: a second controller or reference on the domain does not take over.

The gate's rules on a fake graph first (no ROS), then the graph: a second, well-formed
controller process answering every state, and a second reference streaming another
trajectory. Before the gate, a second controller raised the MSE from 3e-10 to 9e-4 m²
and drove internal-force spikes of 120-155 N. (The restart hand-over is asserted in
test_faults.py, where the controller is SIGKILLed and restarted.)
"""

import json
import re
import subprocess
import sys
import time
from types import SimpleNamespace

from graph_wait import run_all

from dualarm_ros.runtime.diagnostics import Counter
from dualarm_ros.runtime.sources import CHECK_EVERY_NS, SourceGate

PY = sys.executable
MS = 1_000_000


class FakeNode:
    """What a gate uses of a node: its idle queue (run at once here) and the graph."""

    def __init__(self):
        self.publishers = {}   # topic -> [(gid bytes, node name)]
        self.idle = SimpleNamespace(add=self._run)
        self.logged = []

    def _run(self, job):
        out = job() if callable(job) else job
        if out is not None and hasattr(out, "__next__"):
            for _ in out:
                pass

    def get_publishers_info_by_topic(self, topic):
        return [SimpleNamespace(endpoint_gid=list(g), node_name=n, node_namespace="/")
                for g, n in self.publishers.get(topic, [])]

    def get_logger(self):
        return SimpleNamespace(info=self.logged.append, warn=self.logged.append, error=self.logged.append)


def gid(participant: int, entity: int = 1) -> bytes:
    return bytes([1, 15] + [participant] * 10) + entity.to_bytes(4, "big")


def test_gate_follows_the_first_source_and_rejects_the_others():
    node, rejected = FakeNode(), Counter()
    node.publishers["/joint_commands"] = [(gid(1), "controller"), (gid(2), "intruder")]
    gate = SourceGate(node, "controller", "commands", ["/joint_commands"], rejected, timeout_s=0.5)
    assert gate.admit(gid(1), 0)
    assert gate.admit(gid(1, entity=7), 1 * MS)  # another writer of the same participant
    assert not gate.admit(gid(2), 2 * MS)
    assert not gate.admit(gid(2), 3 * MS)
    assert rejected == {gate.reason: 2}
    assert any("following commands from /controller" in m for m in node.logged), node.logged
    assert any("rejecting commands on /joint_commands from /intruder" in m and "follows /controller" in m
               for m in node.logged), node.logged
    d = gate.diagnostics()
    assert d["source: controller"].startswith("/controller") and "2 rejected" in d["other sources: controller"]
    assert gate.handovers == 0


def test_gate_hands_over_after_silence_and_when_the_source_left_the_graph():
    node, rejected = FakeNode(), Counter()
    node.publishers["/joint_commands"] = [(gid(1), "controller"), (gid(2), "controller")]
    gate = SourceGate(node, "controller", "commands", ["/joint_commands"], rejected, timeout_s=0.5)
    assert gate.admit(gid(1), 0)
    assert not gate.admit(gid(2), 499 * MS)        # silent for less than the timeout: still followed
    assert gate.admit(gid(2), 501 * MS + 1)         # silent for longer: the next source heard
    assert gate.handovers == 1 and abs(gate.handover_gap_ms - 501) < 1e-3
    assert any("hand-over: commands now from /controller" in m and "sent nothing for more than 500 ms" in m
               for m in node.logged), node.logged
    # Source 2 leaves the graph while 3 sends: handed over once the graph has missed it
    # twice (checked at most every CHECK_EVERY_NS), long before a 10 s timeout.
    gate = SourceGate(node, "controller", "commands", ["/joint_commands"], rejected, timeout_s=10.0)
    assert gate.admit(gid(2), 0)
    node.publishers["/joint_commands"] = [(gid(3), "controller")]
    t, checks = 1, 0
    while not gate.gone:
        assert not gate.admit(gid(3), t)
        checks += 1
        assert checks <= 3, "not handed over after the followed source left the graph"
        t += CHECK_EVERY_NS
    assert gate.admit(gid(3), t)
    assert gate.handovers == 1
    assert any("which left the graph" in m for m in node.logged), node.logged


def _epoch(ra) -> int:
    line = ra.wait_line(r"wall clock, epoch \d+", "the plant's start-up line")
    return int(re.search(r"epoch (\d+)", line).group(1))


def _diag(summary, node):
    return summary[f"{node}_diagnostics"]


def test_a_second_controller_does_not_take_the_plant_over(ros_env, tmp_path):
    """A second controller process (the real one, renamed, its own state topic moved aside so
    run_all's monitor does not mix it in) answers every state for 6 s: the plant rejects all
    of its commands under their own reason, names it, and tracks as without it."""
    ra = run_all(["--clock", "wall", "--duration", "16", "--output", str(tmp_path), "--timing", str(tmp_path / "timing")], ros_env)
    try:
        epoch = _epoch(ra)
        ra.wait_plant_time(2)
        second = subprocess.Popen(
            [PY, "-m", "dualarm_ros.nodes.controller", "--ros-args", "-r", "__node:=controller_b",
             "-r", "controller/state:=/controller_b/state", "-r", "diagnostics:=/controller_b/diagnostics",
             "-p", "scenario:=paper", "-p", f"epoch_ns:={epoch}", "-p", "sim.duration:=30.0"],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            ra.wait_line(r"rejecting commands on /joint_commands from /controller_b", "the plant naming controller_b")
            time.sleep(6.0)  # the second controller answers every state meanwhile (not a wait for anything)
        finally:
            second.terminate()
            second_out = second.communicate(timeout=60)[0]
        out = ra.finish(180)
    finally:
        ra.kill()
    assert ra.returncode == 0, out[-3000:]
    assert "following states and wrenches from /plant" in second_out, second_out[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    plant = _diag(summary, "plant")
    foreign = int(plant.get("rejected: from a controller other than the one followed", 0))
    print(f"second controller: {foreign} commands rejected; MSE {summary['mse']}, in time {summary['mse_in_time']}; "
          f"internal force error rms {summary['internal_force_error_rms_N']:.4f} N, "
          f"max {summary['internal_force_error_max_N']:.4f} N")
    assert foreign >= 1000, plant  # it answered states for seconds
    assert plant["source handovers: controller"] == "0", plant
    assert "/controller_b" in plant["other sources: controller"], plant
    assert summary["mse_instants_in_time"] >= 3, summary  # of the 6 paper instants in 16 s
    assert max(summary["mse_in_time"]) <= 1e-8, summary  # with a takeover: 9e-4


def test_a_second_reference_is_ignored(ros_env, tmp_path):
    """A second reference node streaming another scenario's trajectory (the circle) from
    the start: the controller follows the first it heard and tracks the paper's."""
    ra = run_all(["--clock", "wall", "--duration", "16", "--output", str(tmp_path), "--timing", str(tmp_path / "timing")], ros_env)
    second = None
    try:
        epoch = _epoch(ra)
        second = subprocess.Popen(
            [PY, "-m", "dualarm_ros.nodes.reference", "--ros-args", "-r", "__node:=reference_b",
             "-p", "scenario:=circle", "-p", f"epoch_ns:={epoch}", "-p", "sim.duration:=30.0"],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        out = ra.finish(180)
    finally:
        ra.kill()
        if second is not None:
            second.terminate()
            second.communicate(timeout=60)
    assert ra.returncode == 0, out[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    ctrl = _diag(summary, "controller")
    print(f"second reference: controller {ctrl.get('source: reference')}, others "
          f"{ctrl.get('other sources: reference')}; MSE {summary['mse']}")
    assert ctrl["source: reference"].startswith("/reference "), ctrl
    assert "/reference_b" in ctrl.get("other sources: reference", ""), ctrl
    assert int(ctrl.get("rejected: from a reference other than the one followed", 0)) > 0, ctrl
    assert summary["mse_instants_in_time"] >= 3, summary  # of the 6 paper instants in 16 s
    assert max(summary["mse_in_time"]) <= 1e-8, summary


def test_gate_follows_an_unnamed_source_on_trust_then_lets_a_stranger_go():
    """Under an expected name, a source the graph does not name yet is followed on trust
    (the lockstep sends each state once); once the graph names it, a stranger is let go."""
    node, rejected = FakeNode(), Counter()
    gate = SourceGate(node, "controller", "commands", ["/joint_commands"], rejected, timeout_s=10.0,
                      expect="/controller")
    node.idle.add = lambda job: node.__dict__.setdefault("queued", []).append(job)  # run later, by hand
    assert gate.admit(gid(5), 0)                       # not in the graph yet: on trust
    node.publishers["/joint_commands"] = [(gid(5), "intruder"), (gid(1), "controller")]
    for job in node.queued:
        node._run(job)
    assert gate.followed is None and gate.gone         # named now, and not /controller
    assert any("not /controller: no longer followed" in m for m in node.logged), node.logged
    assert not gate.admit(gid(5), 1)                   # the intruder, named: refused
    assert gate.admit(gid(1), 2)                       # the expected controller


def test_gate_lets_go_of_a_source_the_graph_never_names(monkeypatch):
    """A bare DDS writer (no ROS node) followed on trust is let go after VERIFY_S."""
    import dualarm_ros.runtime.sources as sources

    monkeypatch.setattr(sources, "VERIFY_S", 0.0)
    node, rejected = FakeNode(), Counter()
    gate = SourceGate(node, "controller", "commands", ["/joint_commands"], rejected, timeout_s=10.0,
                      expect="/controller")
    assert gate.admit(gid(6), 0)
    assert gate.followed is None and gate.gone, "not let go"
    assert any("has not named in 0 s" in m for m in node.logged), node.logged
