"""An observer that dies or stalls never costs the loop a tick (wall clock), judged on the whole run.

The recorder is SIGKILLed, or stopped for 5 s (SIGSTOP, then SIGCONT, as a suspended
process would be), 8 s into a 15 s wall-clock run of the default graph. Over shared
memory (what rmw_fastrtps sets up under LOCALHOST) Fast DDS reopened a dead reader's port
inside the plant's ``publish``, waiting 2 s on its mutex (measured: MSE 5e-2 m² and 12,072
of 15,000 ticks after a SIGKILL). The loop's processes use UDP on loopback
(``dualarm_ros.runtime.transport``), where a datagram to a dead or full socket is dropped,
and run above the observers (nice), so a recorder working through its backlog takes only
what the loop leaves.

The run is judged as a whole (``tests/live_judge.py``): no safe hold, no late command,
every tick commanded, the error nominal at every paper instant, the internal-force error
under 1 N, and the run equal to the offline simulation.
"""

import os
import signal
import time

import pytest

from graph_wait import child_pid, run_all
from live_judge import describe, load, problems

pytestmark = pytest.mark.ros

#: Plant time (s) the fault comes at, and the run's length: two paper instants (every 3 s)
#: at least fall after the fault, one of them while a stopped recorder is still stopped.
FAULT_AT_S, DURATION_S = 8.0, 15


@pytest.mark.wall
@pytest.mark.parametrize("fault", ["kill", "stop"])
def test_a_recorder_that_dies_or_stalls_costs_the_loop_nothing(ros_env, tmp_path, fault):
    ra = run_all(["--clock", "wall", "--duration", str(DURATION_S), "--record", str(tmp_path / "bag"),
                  "--output", str(tmp_path / "run")], ros_env)
    try:
        fault_at = ra.wait_plant_time(FAULT_AT_S)
        rec = child_pid(ra.pid, "dualarm_ros.record")
        if fault == "kill":
            os.kill(rec, signal.SIGKILL)
        else:
            os.kill(rec, signal.SIGSTOP)
            time.sleep(5.0)  # the stall itself, not a wait for anything
            os.kill(rec, signal.SIGCONT)
        out = ra.finish(240)
    finally:
        ra.kill()
    print(f"recorder {fault} at t = {fault_at:.3f} s: {describe(tmp_path / 'run')}")
    bad = problems(tmp_path / "run")
    assert not bad, "; ".join(bad) + "\n" + out[-3000:]
    s, _ = load(tmp_path / "run")
    if fault == "kill":
        # The recording failed, so the run says so (an ERROR naming it); the loop lost nothing.
        assert ra.returncode == 1 and "the recorder exited with code -9" in out, out[-3000:]
        assert s["verdict"] == "ERROR" and "'record' exited with code -9" in s["verdict_line"], s["verdict_line"]
    else:
        assert ra.returncode == 0 and s["verdict"] == "OK", out[-3000:]
