"""The default wall-clock graph, judged on the whole run: on this machine, under a CPU limit,
and without real-time priority (``tests/live_judge.py`` says what a run must show).

Each run is 15 s of plant time with the recorder on (and once without), as a user runs it.
The composed graph hands states and commands over in-process, so a run that lost no tick
equals the offline simulation; a collapse (safe holds, late commands, the error growing)
fails every criterion at once.
"""

import os
from pathlib import Path

import pytest

from graph_wait import run_all
from live_judge import describe, problems

pytestmark = pytest.mark.ros

DURATION_S = 15


def _run(ros_env, tmp_path, *extra, record=True):
    args = ["--clock", "wall", "--duration", str(DURATION_S), "--output", str(tmp_path / "run"), *extra]
    if record:
        args += ["--record", str(tmp_path / "bag")]
    ra = run_all(args, ros_env)
    out = ra.finish(240)
    print(describe(tmp_path / "run"))
    return ra.proc.returncode, out


def _judge(tmp_path, code, out):
    bad = problems(tmp_path / "run")
    assert not bad, "; ".join(bad) + "\n" + out[-3000:]
    assert code == 0, out[-3000:]
    assert "OK:" in out.splitlines()[-1], out[-3000:]


@pytest.mark.wall
def test_default_graph_with_the_recorder(ros_env, tmp_path):
    _judge(tmp_path, *_run(ros_env, tmp_path))


@pytest.mark.wall
@pytest.mark.parametrize("record", [True, False], ids=["recorder", "no-recorder"])
def test_default_graph_without_real_time_priority(ros_env, tmp_path, record):
    _judge(tmp_path, *_run(ros_env, tmp_path, "--no-rt", record=record))


def _cgroup_writable() -> str | None:
    from dualarm_ros.launch.cpulimit import ROOT

    if not (ROOT / "cgroup.procs").exists():
        return f"no cgroup v1 cpu controller at {ROOT}"
    if not os.access(ROOT, os.W_OK):
        return f"{ROOT} is not writable (not root)"
    return None


@pytest.mark.wall
def test_default_graph_on_1_2_cores_without_a_real_time_budget(ros_env, tmp_path):
    """A slower machine on purpose: every process of the run in a cgroup with 1.2 cores of
    quota (10 ms period) and no real-time budget (run_all --cpu-limit)."""
    why = _cgroup_writable()
    if why:
        if os.environ.get("CI"):
            pytest.fail(f"--cpu-limit cannot be tested here: {why}; CI must run as root")
        pytest.skip(f"--cpu-limit needs root and cgroup v1: {why}")
    code, out = _run(ros_env, tmp_path, "--cpu-limit", "1.2")
    _judge(tmp_path, code, out)
    from live_judge import load

    s, _ = load(tmp_path / "run")
    assert s["cpu_limit"]["cores"] == 1.2 and s["cpu_limit"].get("nr_periods", 0) > 0, s.get("cpu_limit")


def test_cpu_limit_out_of_range_is_refused_before_anything_starts(ros_env, tmp_path):
    ra = run_all(["--clock", "wall", "--duration", "1", "--cpu-limit", "0", "--output", str(tmp_path)], ros_env)
    out = ra.finish(60)
    assert ra.proc.returncode == 2, out
    assert f"--cpu-limit 0 is out of range: allowed (0.01, {os.cpu_count()}] cores" in out, out
    assert not (Path(tmp_path) / "summary.json").exists()
