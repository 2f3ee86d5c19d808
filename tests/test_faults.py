"""Faults the graph must survive: real node processes, each test on its own ROS_DOMAIN_ID
with loopback-only discovery (fixture ``ros_env``). Speed is reported, never asserted."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from graph_wait import UNTIL_STOPPED_S, Observer, child_pid, log_plant_time, plant_epoch, run_all, wait_for_bytes

from dualarm_ros.launch.monitor import RECOVERED_M
from dualarm_ros.run_all import EXIT_INTERRUPTED
from dualarm_ros.runtime.sources import SOURCE_TIMEOUT_S

pytestmark = pytest.mark.ros
HERE = Path(__file__).parent
PY = sys.executable

#: The tracking error |e| (m) on a progress line.
E_OF = re.compile(r"\|e\| = +([0-9.e+-]+|nan) m")


@pytest.mark.wall
def test_controller_sigkill_watchdog_holds_then_restart_recovers(ros_env, tmp_path):
    """SIGKILL the controller mid-run: the plant's watchdog holds within 10 ms of plant time
    and the object stays put; with --restart the new controller re-acquires the state and
    tracking recovers; run_all reports the recovery time.

    Nothing here bounds how long a restart takes (a new process on a loaded machine:
    1.8-9.7 s measured under three CPU burners on two cores): the run is long and is
    stopped (SIGINT) once tracking is back, and every bound is a plant-time fact."""
    ra = run_all(["--clock", "wall", "--duration", str(UNTIL_STOPPED_S), "--restart", "controller", "--output",
                  str(tmp_path)], ros_env)
    try:
        epoch = plant_epoch(ra)
        ra.wait_plant_time(4)
        os.kill(child_pid(ra.pid, "dualarm_ros.nodes.controller"), signal.SIGKILL)
        killed_ns = time.time_ns()  # after kill() returned: the controller sent nothing later
        seen = ra.line_count()
        line = ra.wait_line(r"hand-over: commands now from /controller", "the plant following the restarted controller",
                            start=seen)
        handover_s = log_plant_time(line, epoch)

        def tracking(t, text):  # a progress line shows the newest state's plant time and |e|
            e = E_OF.search(text)
            return t >= handover_s and e is not None and float(e.group(1)) < RECOVERED_M

        # Then tracking back within RECOVERED_M (past the hand-over: the new controller's
        # states), and a second more of the run.
        back, _ = ra.wait_progress(tracking, f"|e| < {RECOVERED_M:g} m after the restart", start=seen)
        ra.wait_plant_time(back + 1.0)
        out = ra.interrupt()
    finally:
        ra.kill()
    print(out)
    assert ra.returncode == EXIT_INTERRUPTED, out[-3000:]
    assert "child 'controller' exited with code -9" in out and "restarting it" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    (ev,) = [e for e in summary["child_events"] if e["child"] == "controller"]
    assert ev["action"] == "restarted"
    # Re-acquired and recovered (|e| < 1 mm for 0.1 s): run_all finds no recovery time if
    # tracking never came back.
    assert ev["commanding_again_after_s"] > 0, ev
    assert "recovery_time_s" in ev and ev["recovery_time_s"] >= ev["commanding_again_after_s"], ev
    plant = summary["plant_diagnostics"]
    assert int(plant["watchdog_engagements"]) >= 1
    # The plant's own account: the hold began 10 ms of plant time after its last valid command.
    assert abs(float(plant["hold_after_last_command_ms"]) - 10.0) < 1e-6, plant
    # Independent accounts: run_all's monitor saw the controller's output up to
    # last_command_s (it can miss what a SIGKILLed process had in flight: 0.1 s of it under
    # load), so the hold began at least 10 ms after that; and the controller sent nothing
    # stamped after the kill (plant time is wall time since the epoch, and a command is
    # stamped with a tick already begun), so the hold began at most 10 ms after it (plus two
    # periods: a state may go out ahead of its tick's deadline, and the printed t is rounded).
    killed_s = (killed_ns - summary["epoch_ns"]) / 1e9
    hold_from = [float(t) for t in re.findall(r"no valid command for \d+ periods at t = ([0-9.]+) s", out)]
    after = [h for h in hold_from if h > ev["last_command_s"] - 1e-9]
    assert after, (hold_from, ev)
    print(f"hold from t = {min(after):.3f} s: {min(after) - ev['last_command_s']:.3f} s after the last command "
          f"run_all saw, {min(after) - killed_s:.3f} s after the kill")
    assert 0.010 - 1e-9 <= min(after) - ev["last_command_s"], (min(after), ev)
    assert min(after) <= killed_s + 0.010 + 0.002, (min(after), killed_s, ev)
    # The hold the kill caused, not one the load caused before it (under load the controller
    # can start late and pause while it pulls the object onto the trajectory: that hold
    # coasted 108 and 118 mm). Gravity compensation plus damping: the object coasts about
    # 64 ms of its speed and stays put, whatever the hold's length (15-25 mm measured; the
    # trajectory's top speed, 0.42 m/s, gives 27 mm). The bound leaves room for an object
    # off the trajectory at the kill; without damping it would coast on at ~0.4 m/s, and
    # without gravity compensation fall, for the whole restart (>= 1.8 s).
    holds = re.findall(r"no valid command for \d+ periods at t = ([0-9.]+) s.*?the object moved ([0-9.]+) mm during it",
                       out, re.S)
    moved = [float(m) for t, m in holds if float(t) == min(after)]
    assert moved and moved[0] < 50.0, (holds, min(after))
    assert plant["mode"] == "command"
    # The plant followed the new controller: a hand-over after the old one's silence (a
    # SIGKILLed participant stays in the graph until its lease expires), logged with the gap.
    assert re.search(r"hand-over: commands now from /controller .*which sent nothing for more than", out), out[-3000:]
    assert plant["source handovers: controller"] == "1", plant
    gap_ms = float(plant["last handover gap ms: controller"])
    print(f"hand-over on restart: {gap_ms:.0f} ms from the last command of the old controller to the first "
          f"of the new (commanding again after {ev['commanding_again_after_s']:.3f} s of plant time)")
    # Not before the old controller had been silent for the gate's timeout. (No upper bound:
    # the gap is how long the restart took, on arrival times.)
    assert gap_ms > SOURCE_TIMEOUT_S * 1e3, plant


def _stall_once(ros_env, out_dir):
    """One 7 s wall-clock run with plant and controller stopped for 60 ms at t = 3 s:
    (stall window in plant time, late states answered, safe holds' start times)."""
    ra = run_all(["--clock", "wall", "--no-compose", "--duration", "7", "--output", str(out_dir)], ros_env)
    try:
        ra.wait_plant_time(3)
        pids = [child_pid(ra.pid, f"dualarm_ros.nodes.{n}") for n in ("plant", "controller")]
        stalled_ns = time.time_ns()
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        time.sleep(0.06)  # the stall itself, not a wait for anything
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
        resumed_ns = time.time_ns()
        out = ra.finish(180)
    finally:
        ra.kill()
    assert ra.returncode == 0, out[-3000:]
    summary = json.loads((out_dir / "summary.json").read_text())
    stall = ((stalled_ns - summary["epoch_ns"]) / 1e9, (resumed_ns - summary["epoch_ns"]) / 1e9)  # plant time
    holds = [float(t) for t in re.findall(r"no valid command for \d+ periods at t = ([0-9.]+) s", out)]
    return stall, int(summary["controller_diagnostics"]["late_states_answered"]), holds


@pytest.mark.wall
def test_machine_stall_is_caught_up_with_the_loop_closed(ros_env, tmp_path):
    """Plant and controller both stopped for 60 ms (SIGSTOP, as when the machine stalls).
    The plant catches up state by state, waiting up to graph.catch_up_wait for each answer,
    and the controller answers each late state: the missed ticks get their own commands and
    the watchdog (10 ms) does not engage. With graph.catch_up_wait = 0 the same stall
    engaged it in 2 of 2 runs (the plant ran the missed ticks on the held command).

    A machine loaded far beyond its cores can engage the watchdog by itself, stall or not
    (the controller gets no CPU for 10 ms), so the stall is tried up to three times: the
    catch-up must keep the loop closed through it once. Without the catch-up it never does."""
    tries = []
    for attempt in range(3):
        stall, answered, holds = _stall_once(ros_env, tmp_path / f"try{attempt}")
        # No hold began during the stall or the catch-up after it (on the wall clock, plant
        # time is wall time since the epoch); most of the ~60 states of the stall answered late.
        during = [h for h in holds if stall[0] - 0.01 <= h <= stall[1] + 1.0]
        tries.append((stall, answered, during))
        print(f"stall from t = {stall[0]:.3f} s to {stall[1]:.3f} s; late states answered {answered}; "
              f"holds during or after it {during}")
        if not during and answered >= 40:
            return
    pytest.fail(f"the stall engaged the watchdog or went unanswered in 3 of 3 tries: {tries}")


def test_recovery_is_measured_from_the_controllers_last_tick_not_from_when_death_was_seen():
    """run_all notices a death late (its plant time lags the stream by tens of ms): the
    recovery figures still start at the controller's last tick before the pause."""
    import numpy as np

    from dualarm_ros.run_all import recovery
    from dualarm_sim.analysis.run_arrays import RunArrays

    dt = 0.001
    t = np.concatenate([np.arange(0, 4.339 + 1e-9, dt), np.arange(5.6, 8.0, dt)])
    e = np.where((t > 5.6) & (t < 6.1), 5e-3, 1e-5)[:, None] * np.ones((1, 2))
    arrays = RunArrays(ticks=np.rint(t / dt).astype(np.int64), t=t, e=e, e_FI=np.zeros((t.size, 4)),
                       tau=np.zeros((t.size, 2, 2)))
    ev = recovery({"child": "controller", "died_at_s": 4.288}, arrays, dt)
    assert ev["last_command_s"] == pytest.approx(4.339)
    assert ev["commanding_again_after_s"] == pytest.approx(5.6 - 4.339)
    assert ev["recovery_time_s"] == pytest.approx(6.1 - 4.339, abs=2 * dt)


@pytest.mark.wall
def test_plant_killed_controller_stops_and_reports_error(ros_env, tmp_path):
    """Without the plant the controller sees its state go stale, stops commanding and
    reports ERROR on /diagnostics, while its loop keeps running."""
    epoch = time.time_ns() + int(4e9)
    obs = Observer(ros_env)
    logs = {n: open(tmp_path / f"{n}.log", "w") for n in ("plant", "controller", "reference")}
    procs = {n: subprocess.Popen([PY, "-m", f"dualarm_ros.nodes.{n}", "--ros-args", "-p", f"epoch_ns:={epoch}",
                                  "--log-level", "error"], env=ros_env, stdout=logs[n], stderr=subprocess.STDOUT)
             for n in logs}
    ctrl = "dualarm/controller"
    try:
        before = obs.wait(ctrl, lambda s: s["level"] == 0 and int(s["values"].get("commands", 0)) > 1000,
                          "the controller commanding (OK, more than 1000 commands)")
        procs["plant"].send_signal(signal.SIGKILL)
        procs["plant"].wait(10)
        killed = time.monotonic()
        after = obs.wait(ctrl, lambda s: s["level"] == 2, "the controller reporting ERROR after the plant was killed",
                         since=killed)
        later = obs.wait(ctrl, lambda s: True, "a controller status 2 s later", since=after["t"] + 2.0)
    finally:
        obs.stop()
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    assert before["level"] == 0, before
    assert "stale state" in after["message"] and "not commanding" in after["message"], after
    a, c = after["values"], later["values"]
    assert later["level"] == 2 and int(c["commands"]) == int(a["commands"]), (after, later)  # no new commands
    assert int(c["ticks"]) > int(a["ticks"]), (after, later)  # while its loop keeps running
    assert procs["controller"].returncode in (0, -signal.SIGINT)


#: A bag larger than this is past its first chunk (measured on the sim clock: header,
#: schemas and channels 14 KB, then about 200 KB with the first chunk).
FIRST_CHUNK_BYTES = 100_000


def test_recorder_killed_graph_keeps_running_and_bag_is_recoverable(ros_env, tmp_path):
    """SIGKILL the recorder mid-run (sim clock): the launcher says so and the graph runs to
    the end of its 8 s with the controller tracking; --repair makes the bag readable, its
    messages counted.

    Known defect, reported, not asserted here: a SIGKILLed subscriber makes Fast DDS's
    shared-memory transport block the plant's publishing for 1-2 s, longer than
    graph.lockstep_timeout, so the plant steps some periods on its own under the
    watchdog (CI: 7981 of 8000 ticks commanded, 2 engagements). The test warns with the
    figures while that lasts."""
    bag = tmp_path / "bag"
    ra = run_all(["--clock", "sim", "--duration", "8", "--record", str(bag), "--output", str(tmp_path / "out")],
                 ros_env)
    try:
        rec = child_pid(ra.pid, "dualarm_ros.record")
        ra.wait_plant_time(1)
        wait_for_bytes(bag / "bag_0.mcap", FIRST_CHUNK_BYTES)  # past the first chunk
        alive = Path(f"/proc/{rec}").exists()
        if alive:
            os.kill(rec, signal.SIGKILL)
        out = ra.finish(240)
        assert alive, "the recorder was gone before it was killed:\n" + out[-3000:]
    finally:
        ra.kill()
    assert "the recorder exited with code -9" in out and "the graph keeps running" in out, out[-3000:]
    assert ra.returncode == 1, out[-3000:]  # the run completed, but its recording did not
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    plant = summary["plant_diagnostics"]
    # It ran to its end: the plant made every step of the 8 s (its final count), and the
    # controller tracked over every tick run_all saw.
    assert int(plant["steps"]) == 8000, plant
    assert max(summary["mse"]) < 1e-8, summary["mse"]
    engaged = int(plant["watchdog_engagements"])
    if engaged:
        warnings.warn(f"known defect: after the recorder's SIGKILL the plant stepped on its own under the watchdog "
                      f"({engaged} engagements, {plant['hold_steps']} periods held; {summary['ticks']} of 8000 ticks "
                      "commanded): Fast DDS's shared-memory transport blocked its publishing")
    rep = subprocess.run([PY, "-m", "dualarm_ros.record", "--repair", str(bag)], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0, rep.stdout + rep.stderr
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        n = sum(1 for _ in reader.messages())
        assert n > 1000 and n == reader.message_count


FOREIGN_COMMANDS = "from a controller other than the one followed"


@pytest.mark.wall
def test_rogue_publisher_is_rejected_and_the_loop_keeps_running(ros_env, tmp_path):
    """A flood of malformed and out-of-range commands on the command topic (10 kHz asked
    for 5 s) from a process that is not the controller the plant follows: the plant
    rejects and counts them, stays finite, and the real controller keeps the object on
    track. The flood's rate and the loop's timing under it are printed
    (targets live in the bench)."""
    ra = run_all(["--clock", "wall", "--no-compose", "--duration", "20", "--output", str(tmp_path)], ros_env)
    try:
        ra.wait_plant_time(2)
        # The rogue waits for the plant's subscription, then floods for 5 s; 20 s of plant
        # time leave room for its start-up on a loaded machine.
        rogue = subprocess.run([PY, str(HERE / "rogue.py"), "5", "10000"], env=ros_env, capture_output=True,
                               text=True, timeout=120)
        flood_inside_run = ra.proc.poll() is None
        out = ra.finish(180)
    finally:
        ra.kill()
    assert rogue.returncode == 0, rogue.stderr[-2000:]
    sent = json.loads(rogue.stdout.strip().splitlines()[-1])
    assert flood_inside_run, "the run ended before the flood did: the test's set-up, not the graph\n" + out[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    plant, ctrl = summary["plant_diagnostics"], summary["controller_diagnostics"]
    print(f"rogue sent {sent['sent']} at {sent['rate_hz']:.0f} Hz; plant rejected {plant['commands_rejected']}; "
          f"controller {ctrl['rate_hz']} Hz, period error p99 {ctrl['period_error_ms_p99']} ms; "
          f"latency p99 {plant['latency_ms_p99']} ms; MSE {summary['mse']}; safe holds "
          f"{summary.get('safe_hold_events')}")
    # Every node ran to the end. This is the three-process graph (the gate is what is under
    # test; the composed default has no /joint_commands subscription to flood), whose
    # plant and controller compete with the flood's 10 kHz for two cores: a safe hold there
    # is an ERROR in the verdict (exit 1) and counted below, never a node that died.
    assert not summary["child_events"] and ra.returncode in (0, 1), out[-3000:]
    assert ra.returncode == 0 or summary.get("unexplained_safe_holds", 0) >= 1, out[-3000:]
    # Not the controller the plant follows: every one of them is rejected as such, before
    # any check of its contents (those checks are fuzzed in test_fuzz*.py), and named. The
    # only other rejections allowed are the followed controller's own commands that the
    # flood's CPU load made late (stamp checks), never a content check.
    foreign = int(plant.get(f"rejected: {FOREIGN_COMMANDS}", 0))
    others = {k: int(v) for k, v in plant.items() if k.startswith("rejected: ") and k != f"rejected: {FOREIGN_COMMANDS}"}
    assert set(others) <= {"rejected: stale stamp", "rejected: older than the held command",
                           "rejected: stamp in the future"}, plant
    assert foreign + sum(others.values()) == int(plant["commands_rejected"]) and foreign <= sent["sent"], plant
    assert "rejecting commands on /joint_commands from /rogue" in out, out[-3000:]
    # A flood: more bad commands than the controller's own 1 kHz stream over the 5 s. (Its
    # rate, 10 kHz asked, depends on the CPU the rogue gets, and is printed above.)
    assert sent["sent"] >= 5000, sent
    assert int(plant["commands_rejected"]) >= 0.5 * sent["sent"]
    # The flood costs CPU the loop needs (on two cores: the rogue, the plant rejecting, the
    # controller), so tracking may degrade while it lasts, but not to a loop that lost the
    # object: measured under a 3.3 kHz flood, MSE 3.7e-10 and 4.1e-10 m^2 (2.4e-10 and 2.2e-10
    # without it). Bound: 1 mm RMS (1e-6 m^2); 1 cm RMS (1e-4 m^2) for a run whose CPU
    # starvation brought a safe hold (the verdict's error above), where the object sags.
    bound = 1e-6 if ra.returncode == 0 else 1e-4
    assert all(math.isfinite(v) for v in summary["mse"]) and max(summary["mse"]) < bound, (summary["mse"], bound)
    assert plant["mode"] == "command"
