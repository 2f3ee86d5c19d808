"""An observer that dies or stalls never holds the loop back (wall clock).

The recorder is SIGKILLed, or stopped for 5 s (SIGSTOP, then SIGCONT, as a suspended
process would be), 3 s into a wall-clock run that goes on 8 s past it. Over shared memory (what rmw_fastrtps sets
up under LOCALHOST) Fast DDS then reopened the dead reader's port inside the plant's
``publish``, waiting 2 s on its mutex, again and again (measured: MSE 5e-2 m² and 12,072
of 15,000 ticks after a SIGKILL; the controller logging ``no new state for 2001 ms``).
The loop's processes now use UDP on loopback (``dualarm_ros.runtime.transport``), where a
datagram to a dead or full socket is dropped, never waited for.

What is asserted is the stall's signature, not the machine's timing: the plant ran on past the
fault, no tick began anywhere near the 2 s the middleware waited, the controller never lost the
state, and the tracking at the paper's instants (those no safe hold came shortly before)
is nominal. Safe holds are counted in the summary from the plant's own timing file.
"""

import json
import os
import signal
import time

import pytest

from graph_wait import UNTIL_STOPPED_S, child_pid, run_all

from dualarm_ros.run_all import EXIT_INTERRUPTED

pytestmark = pytest.mark.ros

#: Plant time (s) the fault comes at, and how long the run goes on after it: two paper
#: instants (every 3 s) at least fall after the fault.
FAULT_AT_S, AFTER_S = 3.0, 8.0


def _run_with_recorder_fault(ros_env, tmp_path, fault):
    # A long --duration, stopped by SIGINT once the loop has run AFTER_S past the fault: a
    # slow start on a loaded machine cannot end the run before the fault or before its effect.
    args = ["--clock", "wall", "--duration", f"{UNTIL_STOPPED_S:g}", "--record", str(tmp_path / "bag"),
            "--output", str(tmp_path / "run"), "--timing", str(tmp_path / "timing")]
    ra = run_all(args, ros_env)
    try:
        fault_at = ra.wait_plant_time(FAULT_AT_S)
        rec = child_pid(ra.pid, "dualarm_ros.record")
        if fault == "kill":
            os.kill(rec, signal.SIGKILL)
        else:
            os.kill(rec, signal.SIGSTOP)
            time.sleep(5.0)  # the stall itself, not a wait for anything
            os.kill(rec, signal.SIGCONT)
        ra.wait_plant_time(fault_at + AFTER_S, timeout=240)
        out = ra.interrupt(240)
    finally:
        ra.kill()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    return ra.returncode, out, summary, fault_at


@pytest.mark.parametrize("fault", ["kill", "stop"])
def test_a_recorder_that_dies_or_stalls_does_not_hold_the_loop_back(ros_env, tmp_path, fault):
    code, out, s, fault_at = _run_with_recorder_fault(ros_env, tmp_path, fault)
    plant = s["plant_diagnostics"]
    print(f"recorder {fault} at t = {fault_at:.3f} s: ticks {s['ticks']}, MSE {s['mse']}, in time {s['mse_in_time']} "
          f"({s['mse_instants_in_time']} instants), safe holds {s['safe_holds']}, late commands "
          f"{s['late_command_ticks']}, plant tick late max {plant.get('tick_late_ms_max')} ms, "
          f"e_FI in time max {s['internal_force_error_in_time_max_N']:.4f} N")
    if fault == "kill":
        # The recording failed, so the run says so (an ERROR naming it); the graph ran on.
        assert code in (1, EXIT_INTERRUPTED) and "the recorder exited with code -9" in out, out[-3000:]
        assert s["verdict"] == "ERROR" and "'record' exited with code -9" in s["verdict_line"], s["verdict_line"]
    else:
        assert code == EXIT_INTERRUPTED and s["verdict"] != "ERROR", out[-3000:]
    # The plant's own account: it ran on past the fault (its last 1 s report). (The monitor's
    # tick count is an observer's, which may lose messages on a loaded machine.)
    assert float(plant["sim_time_s"]) >= fault_at + AFTER_S - 1.5, plant
    assert "no new state for" not in out, out[-3000:]
    # The middleware's wait was 2000 ms per send; the longest machine stall measured on
    # this VM was 73 ms.
    assert float(plant["tick_late_ms_max"]) < 1500.0, plant
    # Tracking at the paper's instants no safe hold came shortly before (a loaded machine's
    # start-up may take the first ones): nominal, where a held loop gave 5e-2 m^2.
    assert s["mse_instants_in_time"] >= 1, s
    assert max(s["mse_in_time"]) <= 1e-8, s
    assert "safe_holds" in s and s["safe_holds"] == len(
        [ln for ln in out.splitlines() if "no valid command for" in ln and "safe hold" in ln]), s["safe_holds"]
