"""One source at a time: a second controller or reference on the domain does not take over.

The gate's rules on a fake graph first (no ROS), then the graph: a second, well-formed
controller process answering every state, and a second reference streaming another
trajectory. Before the gate, a second controller raised the MSE from 3e-10 to 9e-4 m²
and drove internal-force spikes of 120-155 N. (The restart hand-over is asserted in
test_faults.py, where the controller is SIGKILLed and restarted.)
"""

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from graph_wait import UNTIL_STOPPED_S, log_plant_time, plant_epoch, run_all

from dualarm_ros.run_all import EXIT_INTERRUPTED
from dualarm_ros.runtime.diagnostics import Counter
from dualarm_ros.runtime.sources import CHECK_EVERY_NS, SourceGate
from dualarm_sim.analysis.metrics import PAPER_INSTANTS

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


#: How long a second source is kept sending once it is named (s of plant time): three of
#: the paper's instants (3 s apart), so that one a load-made safe hold came shortly before
#: (left out of the MSE in time) leaves others to judge by.
SECOND_FOR_S = 9.0

#: The MSE in time (m^2) that counts as tracking as without the second source. A takeover
#: gave 9e-4 (the module's docstring); the controller alone gives 2e-10 to 1e-9, up to 6e-8
#: once a safe hold came shortly before an instant (such instants are left out of
#: mse_in_time) and more where the load made single commands late. 1e-6 is 900 times below
#: a takeover. (A second controller that is the same code on the same states and epoch
#: commands almost what the first does: with the gate removed its commands got through and
#: the MSE stayed at 2e-10, so the test's comparisons of counts are what catch that.)
ALONE_MSE = 1e-6


def _stop(ra) -> str:
    """Stop run_all as Ctrl-C does (every child cleanly, the summary written); its output."""
    out = ra.interrupt()
    assert ra.returncode == EXIT_INTERRUPTED, out[-3000:]
    return out


def _diag(summary, node):
    return summary[f"{node}_diagnostics"]


def _while_named(ra, epoch_ns: int, pattern: str, what: str) -> tuple[float, float]:
    """Wait for the node's log line ``pattern`` (naming the second source it rejects), then
    for :data:`SECOND_FOR_S` more of plant time, however slowly the machine runs:
    ``(since, until)``, plant times (s) between which the second source was sending.

    ``since`` is the line's own stamp (wall time; on the wall clock plant time is wall time
    since the epoch): the source had sent by then. ``until`` is a progress line's plant
    time, which the plant had reached."""
    since = log_plant_time(ra.wait_line(pattern, what), epoch_ns)
    return since, ra.wait_plant_time(since + SECOND_FOR_S)


def _instants_judged(summary, since: float, until: float) -> list[float]:
    """The paper's instants within [since, until] that no safe hold came shortly before."""
    return [w for w in PAPER_INSTANTS if since <= w <= min(until, summary["plant_time_reached_s"])
            and w not in summary["mse_instants_after_hold"]]


@pytest.mark.wall
@pytest.mark.ros
def test_a_second_controller_does_not_take_the_plant_over(ros_env, tmp_path):
    """A second controller process (the real one, renamed, its own state topic moved aside so
    run_all's monitor does not mix it in) answers every state for 9 s of plant time: the
    plant rejects all of its commands under their own reason, names it, and tracks as
    without it. Its own count of commands sent (its timing file) is what the plant's
    rejections are compared with, however many the machine's load let it send."""
    ra = run_all(["--clock", "wall", "--no-compose", "--duration", str(UNTIL_STOPPED_S), "--output", str(tmp_path),
                  "--timing", str(tmp_path / "timing")], ros_env)
    second_timing = tmp_path / "controller_b.npz"
    try:
        epoch = plant_epoch(ra)
        ra.wait_plant_time(2)
        second = subprocess.Popen(
            [PY, "-m", "dualarm_ros.nodes.controller", "--ros-args", "-r", "__node:=controller_b",
             "-r", "controller/state:=/controller_b/state", "-r", "diagnostics:=/controller_b/diagnostics",
             "-p", "scenario:=paper", "-p", f"epoch_ns:={epoch}", "-p", f"sim.duration:={UNTIL_STOPPED_S}",
             "-p", f"timing_file:={second_timing}"],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            since, until = _while_named(ra, epoch, r"rejecting commands on /joint_commands from /controller_b",
                                        "the plant naming controller_b")
        finally:
            second.terminate()
            second_out = second.communicate(timeout=60)[0]
        _stop(ra)
    finally:
        ra.kill()
    assert "following states and wrenches from /plant" in second_out, second_out[-2000:]
    assert second_timing.exists(), second_out[-2000:]
    with np.load(second_timing) as f:
        sent = int(f["commands_sent"][0])
    # Final counts, written at exit: the plant's accepted commands, the followed controller's sent.
    with np.load(tmp_path / "timing" / "plant.npz") as f, np.load(tmp_path / "timing" / "controller.npz") as g:
        accepted, followed_sent = int(f["commands_accepted"][0]), int(g["commands_sent"][0])
        rejected = dict(zip(f["rejected_reasons"].tolist(), f["rejected_counts"].tolist()))
    summary = json.loads((tmp_path / "summary.json").read_text())
    plant = _diag(summary, "plant")
    # the plant's count at exit (its 1 Hz report, in the summary, lags by up to a second)
    foreign = int(rejected.get("from a controller other than the one followed", 0))
    judged = _instants_judged(summary, since, until)
    print(f"plant accepted {accepted} commands, the followed controller sent {followed_sent}; "
          f"second controller: sent {sent} commands, {foreign} rejected, from t <= {since:.3f} s to t >= {until:.3f} s "
          f"(instants in time within: {judged}); MSE {summary['mse']}, in time {summary['mse_in_time']}; "
          f"internal force error rms {summary['internal_force_error_rms_N']:.4f} N, "
          f"max {summary['internal_force_error_max_N']:.4f} N")
    # Every command it sent was rejected as such (a few may be lost on the way under load:
    # best-effort stream; the plant follows the first controller throughout).
    assert sent > 0 and 0.9 * sent <= foreign <= sent, (sent, rejected, plant)
    # and none got through: the plant accepted no more than the followed controller sent.
    assert accepted <= followed_sent, (accepted, followed_sent)
    assert plant["source handovers: controller"] == "0", plant
    assert "/controller_b" in plant["other sources: controller"], plant
    # Tracking as without it, judged at instants while it commanded (SECOND_FOR_S).
    assert judged, (since, until, summary["mse_instants_after_hold"])
    assert max(summary["mse_in_time"]) <= ALONE_MSE, summary


@pytest.mark.wall
@pytest.mark.ros
def test_a_second_reference_is_ignored(ros_env, tmp_path):
    """A second reference node streaming another scenario's trajectory (the circle) from
    the start: the controller follows the first it heard and tracks the paper's, judged
    at the instants while the second streamed (9 s of plant time once named)."""
    ra = run_all(["--clock", "wall", "--no-compose", "--duration", str(UNTIL_STOPPED_S), "--output", str(tmp_path),
                  "--timing", str(tmp_path / "timing")], ros_env)
    second = None
    try:
        epoch = plant_epoch(ra)
        second = subprocess.Popen(
            [PY, "-m", "dualarm_ros.nodes.reference", "--ros-args", "-r", "__node:=reference_b",
             "-p", "scenario:=circle", "-p", f"epoch_ns:={epoch}", "-p", f"sim.duration:={UNTIL_STOPPED_S}"],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        since, until = _while_named(ra, epoch, r"rejecting reference windows on .* from /reference_b",
                                    "the controller naming reference_b")
        _stop(ra)
    finally:
        ra.kill()
        if second is not None:
            second.terminate()
            second.communicate(timeout=60)
    summary = json.loads((tmp_path / "summary.json").read_text())
    ctrl = _diag(summary, "controller")
    judged = _instants_judged(summary, since, until)
    print(f"second reference: controller {ctrl.get('source: reference')}, others "
          f"{ctrl.get('other sources: reference')}; from t <= {since:.3f} s (instants in time since: {judged}); "
          f"MSE {summary['mse']}, in time {summary['mse_in_time']}")
    assert ctrl["source: reference"].startswith("/reference "), ctrl
    assert "/reference_b" in ctrl.get("other sources: reference", ""), ctrl
    assert int(ctrl.get("rejected: from a reference other than the one followed", 0)) > 0, ctrl
    assert judged, (since, until, summary["mse_instants_after_hold"])
    assert max(summary["mse_in_time"]) <= ALONE_MSE, summary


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


def test_a_source_the_graph_never_names_stays_let_go_over_many_cycles(monkeypatch):
    """While our controller is silent, a bare DDS writer sends commands at 1 kHz for 20 s of
    plant time: it is followed on trust once (when ours has been silent for the 0.5 s
    timeout), let go, and never again (before, it was
    followed again each time the 50 ms name look-up came round, some 400 times here). The
    expected controller, once it is back, is followed; so is a let-go source the graph names
    as the expected node after all (a discovery slower than VERIFY_S)."""
    import time

    import dualarm_ros.runtime.sources as sources

    monkeypatch.setattr(sources, "VERIFY_S", 0.0)  # the idle work runs at once: let go at its first look
    node, rejected = FakeNode(), Counter()
    node.publishers["/joint_commands"] = [(gid(1), "controller")]
    gate = SourceGate(node, "controller", "commands", ["/joint_commands"], rejected, timeout_s=0.5,
                      expect="/controller")
    t0 = time.monotonic_ns()  # the gate's look-up times are monotonic ns too
    for i in range(100):
        assert gate.admit(gid(1), t0 + i * MS)         # our controller, then silent
    node.publishers["/joint_commands"].append((gid(6), sources.UNKNOWN_NODE))
    admitted = [i for i in range(100, 20_100) if gate.admit(gid(6), t0 + i * MS)]
    assert admitted == [600], f"the bare writer was followed {len(admitted)} times: {admitted[:5]} ..."
    assert rejected == {gate.reason: 19_999}
    assert sum("has not named in 0 s" in m for m in node.logged) == 1, node.logged
    assert gate.admit(gid(1), t0 + 20_100 * MS)         # our controller again, by name

    node2, rejected2 = FakeNode(), Counter()
    late = SourceGate(node2, "controller", "commands", ["/joint_commands"], rejected2, timeout_s=0.5,
                      expect="/controller")
    t1 = time.monotonic_ns()
    assert late.admit(gid(7), t1) and late.followed is None   # on trust, then let go
    t1 = time.monotonic_ns()
    assert not late.admit(gid(7), t1 + 100 * MS)
    node2.publishers["/joint_commands"] = [(gid(7), "controller")]
    assert late.admit(gid(7), t1 + 200 * MS), "named /controller at last: followed"
