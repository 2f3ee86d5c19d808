"""run_all's progress line and summary tell the truth and say what their figures are.

Unit tests feed :mod:`dualarm_ros.launch.summary` a fake monitor (the states, the nodes'
last reports, the event log); the ROS tests run ``python -m dualarm_ros.run_all`` itself.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dualarm_ros.launch.events import EventLog
from dualarm_ros.launch.summary import print_summary, progress_line, summarize_run, verdict
from dualarm_sim.names import controller_state_names
from dualarm_sim.params.scenario import load_scenario

PY = sys.executable
K = 2
#: /controller/state as the controller publishes it now (the load estimate after the torques) ...
NAMES = tuple(controller_state_names(K))
#: ... and as it might grow next: a field before e_FI shifts every index after it.
NAMES_GROWN = NAMES[:10] + ("grown_field",) + NAMES[10:]
E_FI_TRUE = 0.007  # N, the internal-force error from t = 1 s on
TAU = 15.0  # N*m, every commanded torque: what an index-based read took for e_FI


def state_values(names, k_tick: int) -> tuple:
    """One /controller/state: e = (1e-5, 0) m, e_FI 5 N up to state 1000 (the transient,
    before the t >= 1 s window) and E_FI_TRUE after, torques TAU, load estimate 20 N."""
    v = {"e_x": 1e-5, "e_y": 0.0, "load_hat_x": 20.0, "load_hat_y": -20.0, "grown_field": 99.0}
    for n in names:
        if n.startswith("e_FI_"):
            v[n] = 5.0 if k_tick <= 1000 else (E_FI_TRUE if n == "e_FI_arm1_fx" else -0.001)
        elif n.startswith("tau_arm"):
            v[n] = TAU
    return tuple(v.get(n, 0.0) for n in names)


class FakeMonitor:
    """What summarize_run and progress_line read of :class:`dualarm_ros.launch.monitor.Monitor`."""

    def __init__(self, names=NAMES, ticks=2001, diag=None, log=None, collecting=True, lockstep=True):
        self.states = [(kk * 1_000_000, state_values(names, kk), tuple(names)) for kk in range(ticks)]
        self.diag = diag if diag is not None else {}
        self.log = log if log is not None else EventLog()
        self.collecting, self.lockstep = collecting, lockstep

    def stamped(self, key):
        return self.states if key == "state" else []

    def latest(self, key):
        if key != "state" or not self.states or not self.collecting:
            return None
        _, values, names = self.states[-1]
        return SimpleNamespace(name=list(names), position=list(values))


def run_args(tmp_path, clock="sim", **kw):
    base = dict(clock=clock, duration=2.0, scenario="paper", params_file=None, set=["controller.K_I=0.6"],
                output=tmp_path / "out", record=None, compose=clock == "sim", rt=True)
    base.update(kw)
    return SimpleNamespace(**base)


DIAG = {"dualarm/controller": (b"\x00", "running", {"rate_hz": "999.9000", "compute_ms_p99": "0.0600",
                                                    "period_error_ms_p99": "0.1000", "input_rejected": "0"}),
        "dualarm/plant": (b"\x00", "finished", {"sim_time_s": "2.000000", "steps": "2000", "latency_ms_p99": "0.4",
                                                "tick_late_ms_max": "0.7", "watchdog_engagements": "0",
                                                "commands_rejected": "0"})}


# ------------------------------------------------------------------ progress line
@pytest.mark.parametrize("names", [NAMES, NAMES_GROWN], ids=["load_hat_appended", "field_inserted"])
def test_progress_line_takes_every_field_by_name(names):
    line = progress_line(FakeMonitor(names), 2.0, 3.0)
    assert f"max|e_FI| = {E_FI_TRUE:8.3e} N" in line, line
    assert "|e| = 1.000e-05 m" in line, line


def test_progress_line_says_what_it_waits_for_before_the_first_state():
    line = progress_line(FakeMonitor(ticks=0), 0.0, 1.0)
    assert "waiting for the first /controller/state" in line and "nan" not in line, line
    assert line.startswith("t =   0.000 s"), line  # what tests/graph_wait.py reads
    # sim clock, composed graph: the states stay in the graph's process, figures come by /diagnostics
    mon = FakeMonitor(collecting=False)
    line = progress_line(mon, 0.0, 1.0)
    assert "waiting for the controller's first figures on /diagnostics" in line and "nan" not in line, line
    mon.diag = {"dualarm/controller": (0, "running (lockstep)", {"tracking_error_m": "2.5e-05",
                                                                 "internal_force_error_max_N": "7.0e-03"})}
    line = progress_line(mon, 1.0, 2.0)
    assert "|e| = 2.500e-05 m  max|e_FI| = 7.000e-03 N" in line and "nan" not in line, line


def test_progress_line_counts_live_parameter_changes():
    mon = FakeMonitor()
    assert "live parameter change" not in progress_line(mon, 1.0, 2.0)
    mon.log.parameter_change(1_000_000_000, "/controller", "controller.K_I", 0.7)
    assert "1 live parameter change " in progress_line(mon, 1.0, 2.0)


# ------------------------------------------------------------------ summary
@pytest.mark.parametrize("names", [NAMES, NAMES_GROWN], ids=["load_hat_appended", "field_inserted"])
def test_summary_figures_are_taken_by_name_over_the_window(tmp_path, names):
    s = summarize_run(FakeMonitor(names, diag=DIAG), load_scenario("paper"), 0, run_args(tmp_path), 4.0)
    # The 5 N transient is before t = 1 s; torques and the load estimate are not forces.
    assert s["internal_force_error_max_N"] == pytest.approx(E_FI_TRUE, rel=1e-12)
    assert s["rmse_m"] == pytest.approx([1e-5, 0.0])
    assert s["effort_rms_Nm"] == pytest.approx(TAU)
    assert s["metric_window_s"] == [1.0, pytest.approx(1.999)]
    assert s["units"]["internal_force_error_max_N"] == "N" and s["units"]["mse"] == "m^2 (x, y)"
    assert s["windows"]["internal_force_error_max_N"].startswith("t >= 1 s")
    assert "t = 1 s" in s["windows"]["mse"]  # the only paper instant within a 2 s run


def test_summary_carries_what_it_takes_to_run_it_again(tmp_path):
    pf = tmp_path / "gains.yaml"
    pf.write_text("/**:\n  ros__parameters:\n    controller.K_I: 0.5\n")
    args = run_args(tmp_path, params_file=pf)
    s = summarize_run(FakeMonitor(diag=DIAG), load_scenario("paper"), 0, args, 4.0)
    assert s["scenario"]["name"] == "paper" and s["scenario"]["bundled"] is True
    assert Path(s["scenario"]["file"]).is_file() and len(s["scenario"]["sha256"]) == 64
    assert s["overrides"] == {"set": ["controller.K_I=0.6"], "params_file": str(pf.resolve()),
                              "params_file_sha256": s["overrides"]["params_file_sha256"]}
    assert s["clock"] == "sim" and s["duration_s"] == 2.0
    assert s["version"] == metadata.version("dualarm")
    cmd = shlex.split(s["command"])
    assert cmd[:3] == ["python", "-m", "dualarm_ros.run_all"]
    for opt, val in (("--clock", "sim"), ("--duration", "2"), ("--scenario", "paper"),
                     ("--set", "controller.K_I=0.6"), ("--params-file", str(pf.resolve())),
                     ("--output", str((tmp_path / "out").resolve()))):
        assert cmd[cmd.index(opt) + 1] == val, (opt, cmd)
    assert s["outputs"]["dir"] == str((tmp_path / "out").resolve())


def test_summary_keeps_loop_timing_for_the_wall_clock_only(tmp_path):
    sim = summarize_run(FakeMonitor(diag=DIAG), load_scenario("paper"), 0, run_args(tmp_path, "sim"), 4.0)
    wall = summarize_run(FakeMonitor(diag=DIAG), load_scenario("paper"), 0, run_args(tmp_path, "wall"), 4.0)
    for key in ("rate_hz", "period_error_ms_p99"):
        assert key not in sim["controller_diagnostics"] and key in wall["controller_diagnostics"]
    for key in ("latency_ms_p99", "tick_late_ms_max"):
        assert key not in sim["plant_diagnostics"] and key in wall["plant_diagnostics"]
    assert sim["controller_diagnostics"]["compute_ms_p99"] == "0.0600"  # CPU cost: on both clocks
    assert "wall_s_per_sim_s" in sim and "wall_s_per_sim_s" not in wall
    assert sim["wall_time_includes_startup"] is True


def test_summary_lists_errors_warnings_and_parameter_changes_with_their_times(tmp_path, capsys):
    log = EventLog()
    log.status(-500_000_000, "dualarm/controller", 1, "waiting for wrench or reference", {})
    log.status(0, "dualarm/controller", 0, "running", {})
    log.parameter_change(1_200_000_000, "/controller", "controller.K_I", 0.7)
    log.status(1_500_000_000, "dualarm/controller", 2, "stale state (none new for 60 ms): not commanding", {})
    log.status(1_600_000_000, "dualarm/controller", 2, "stale state (none new for 160 ms): not commanding", {})
    log.status(1_800_000_000, "dualarm/controller", 0, "running", {})
    log.status(1_900_000_000, "dualarm/plant", 0, "running", {"rejected: stale stamp": "3"})
    s = summarize_run(FakeMonitor(diag=DIAG, log=log), load_scenario("paper"), 0, run_args(tmp_path), 4.0)
    assert s["parameter_changes"] == [{"t_s": 1.2, "node": "/controller", "name": "controller.K_I", "value": 0.7}]
    stale = [e for e in s["events"] if e["level"] == "ERROR"]
    assert len(stale) == 1 and stale[0]["t_s"] == 1.5 and stale[0]["until_s"] == 1.8, s["events"]
    assert stale[0]["last_message"].startswith("stale state (none new for 160 ms)")
    print_summary(s)
    lines = capsys.readouterr().out.splitlines()
    assert any("t =    1.200 s  /controller  controller.K_I = 0.7" in ln for ln in lines), lines
    assert any("t =    1.500 s  ERROR dualarm/controller: stale state" in ln and "until t = 1.800 s" in ln
               for ln in lines), lines
    assert any("t =   -0.500 s  WARN  dualarm/controller: waiting for wrench" in ln for ln in lines), lines
    assert any("rejected input: stale stamp: 3" in ln for ln in lines), lines
    last = lines[-1]
    assert last.startswith(f"run_all: outputs in {(tmp_path / 'out').resolve()}; ERROR: 1 error during the run "
                           "(first: t = 1.500 s dualarm/controller: stale state"), last
    assert "1 warning," in last, last  # the start-up WARN is listed, not counted
    assert s["verdict"] == "ERROR" and s["verdict_line"] == last
    assert "nan" not in "\n".join(lines)


def test_verdict_of_a_clean_an_unfinished_and_a_restarted_run(tmp_path):
    s = summarize_run(FakeMonitor(diag=DIAG), load_scenario("paper"), 0, run_args(tmp_path), 4.0)
    level, line = verdict(s)
    assert level == "OK" and line.endswith("; OK: 2 s on the sim clock, no warnings or errors during the run"), line
    short = summarize_run(FakeMonitor(ticks=700), load_scenario("paper"), 0, run_args(tmp_path), 4.0)
    level, line = verdict(short)
    assert level == "INCOMPLETE" and "the plant reached t = 0.699 s of 2 s" in line, line
    s["child_events"] = [{"child": "controller", "exit_code": -9, "died_at_s": 1.0, "action": "restarted"}]
    assert verdict(s)[0] == "WARN"
    s["child_events"][0]["action"] = "stopped the graph"
    level, line = verdict(s)
    assert level == "ERROR" and "child 'controller' exited with code -9" in line, line


def test_a_hold_after_the_runs_end_is_its_teardown_and_one_within_it_an_error(tmp_path):
    """On the wall clock the plant ticks on until run_all stops it; the controller, stopped
    with it, may stop answering first. A 2 s run whose plant held from tick 2003 on (and said
    so at t = 2.003 s) is OK; a hold from tick 1500 on, which no event explains, is an ERROR."""
    from dualarm_ros.launch.summary import explain_holds

    def judged(hold_start):
        log = EventLog()
        t_ns = hold_start * 1_000_000
        log.status(t_ns, "dualarm/plant", 1, "no valid command for 10 periods: safe hold", {})
        timing = {"late_command_ticks": np.arange(hold_start - 10, hold_start), "hold_ticks": np.arange(hold_start, hold_start + 8)}
        s = summarize_run(FakeMonitor(diag=DIAG, log=log), load_scenario("paper"), 0, run_args(tmp_path, "wall"), 4.0,
                          plant_timing=timing)
        explain_holds(s)
        return s, verdict(s)

    s, (level, line) = judged(2003)
    assert (s["safe_holds"], s["hold_ticks"], s["late_command_ticks"]) == (0, 0, 7), s  # 1993-1999 count
    assert level == "OK" and "no warnings or errors during the run" in line, line
    s, (level, line) = judged(1500)
    assert (s["safe_holds"], s["hold_ticks"], s["unexplained_safe_holds"]) == (1, 8, 1), s
    assert level == "ERROR" and "1 safe hold with no known cause" in line and "1 warning" in line, line


# ------------------------------------------------------------------ the real command
def _run_all(args, env, timeout=600):
    return subprocess.run([PY, "-m", "dualarm_ros.run_all", *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.ros
def test_a_real_run_summary_is_truthful_and_reruns_the_same(ros_env, tmp_path):
    out_dir = tmp_path / "run"
    res = _run_all(["--clock", "sim", "--duration", "2", "--output", str(out_dir), "--set", "controller.K_I=0.6"],
                   ros_env)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    s = json.loads((out_dir / "summary.json").read_text())
    assert s["scenario"]["name"] == "paper" and Path(s["scenario"]["file"]).is_file()
    assert s["overrides"]["set"] == ["controller.K_I=0.6"] and s["overrides"]["params_file"] is None
    assert s["clock"] == "sim" and s["duration_s"] == 2.0 and s["version"] == metadata.version("dualarm")
    assert "--set controller.K_I=0.6" in s["command"]
    assert s["units"]["internal_force_error_rms_N"] == "N" and s["metric_window_s"][0] == 1.0
    assert s["windows"]["rmse_m"].startswith("t >= 1 s")
    assert "rate_hz" not in s["controller_diagnostics"] and "latency_ms_p99" not in s["plant_diagnostics"]
    # The figures are those of the arrays it wrote, over t >= 1 s, taken by name.
    run = np.load(out_dir / "run.npz")
    win = run["t"] >= 1.0 - 1e-9
    assert s["internal_force_error_max_N"] == pytest.approx(float(np.abs(run["e_FI"][win]).max()), rel=1e-12)
    assert s["internal_force_error_max_N"] < 1.0  # an N-level force error, not a ~15 N*m torque
    # The last line is the verdict, and it is true: no ERROR, the plant reached the end.
    last = res.stdout.strip().splitlines()[-1]
    assert last == s["verdict_line"], last
    assert s["verdict"] == "OK" and not [e for e in s["events"] if e["level"] == "ERROR"], (s["verdict_line"], s["events"])
    assert s["plant_time_reached_s"] >= 2.0 and last.startswith(f"run_all: outputs in {out_dir.resolve()}; OK: "), last
    assert "nan" not in res.stdout
    # The command it carries runs the same thing: on the sim clock, the same figures.
    again = shlex.split(s["command"])
    again[again.index("--output") + 1] = str(tmp_path / "again")
    res2 = subprocess.run([PY, *again[1:]], env=ros_env, capture_output=True, text=True, timeout=600)
    assert res2.returncode == 0, res2.stdout[-3000:] + res2.stderr[-3000:]
    s2 = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert s2["overrides"] == s["overrides"] and s2["scenario"] == s["scenario"]
    for key in ("mse", "rmse_m", "internal_force_error_rms_N", "effort_rms_Nm"):
        assert s2[key] == pytest.approx(s[key], rel=1e-9, abs=0), key


SET_PARAMETER = """
import sys, rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
rclpy.init()
node = rclpy.create_node("test_summary_setter")
client = AsyncParameterClient(node, "/controller")
assert client.wait_for_services(timeout_sec=120.0), "no /controller parameter services"
future = client.set_parameters([Parameter("controller.K_I", value=0.7)])
rclpy.spin_until_future_complete(node, future, timeout_sec=120.0)
assert future.result().results[0].successful, future.result()
"""


@pytest.mark.wall
@pytest.mark.ros
def test_a_live_parameter_change_and_an_interrupted_run_are_in_the_summary(ros_env, tmp_path):
    from graph_wait import run_all

    ra = run_all(["--clock", "wall", "--duration", "600", "--output", str(tmp_path / "run")], ros_env)
    try:
        ra.wait_plant_time(1.0)
        res = subprocess.run([PY, "-c", SET_PARAMETER], env=ros_env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
        ra.wait_line(r"^t = .* 1 live parameter change ", "the progress line counting the change")
        os.kill(ra.pid, signal.SIGINT)
        out = ra.finish(240)
    finally:
        ra.kill()
    assert ra.returncode == 130, out[-3000:]
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    (change,) = s["parameter_changes"]
    assert change["node"] == "/controller" and change["name"] == "controller.K_I" and change["value"] == 0.7
    assert 1.0 <= change["t_s"] <= s["plant_time_reached_s"], (change, s["plant_time_reached_s"])
    assert f"controller.K_I = 0.7" in out
    last = out.strip().splitlines()[-1]
    assert "; INCOMPLETE: the plant reached t = " in last and "of 600 s" in last, last
    assert "rate_hz" in s["controller_diagnostics"]  # wall clock: the loop timing is kept


def test_the_launch_modules_doctests():
    """dualarm_ros/launch is outside pytest's testpaths: its examples are run here."""
    import doctest

    from dualarm_ros.launch import events, monitor, run_context, summary

    for mod in (events, monitor, run_context, summary):
        res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert res.failed == 0 and res.attempted > 0, (mod.__name__, res)


def test_a_nodes_report_without_samples_prints_them_absent_not_nan(tmp_path, capsys):
    """A 1 ms wall-clock run: the controller's last 1 Hz report came before any tick."""
    diag = dict(DIAG, **{"dualarm/controller": (b"\x00", "running", {
        "rate_hz": "nan", "period_error_ms_p99": "nan", "compute_ms_p99": "nan", "input_rejected": "0"})})
    s = summarize_run(FakeMonitor(diag=diag, ticks=1), load_scenario("paper"), 0,
                      run_args(tmp_path, "wall", duration=0.001), 4.0)
    print_summary(s)
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("  controller (its last report): "))
    assert line == ("  controller (its last report): input_rejected 0, absent: rate_hz, period_error_ms_p99, "
                    "compute_ms_p99 (no sample in the window of its last report)"), line
    assert "nan" not in out.lower().replace("nanoseconds", ""), out


def test_the_summary_covers_the_runs_ticks_not_those_after_it(tmp_path):
    """On the wall clock the plant ticks on until run_all stops it: a 0.5 s run whose
    monitor saw 2001 states summarises ticks 0-499, as the offline 0.5 s run has them."""
    s = summarize_run(FakeMonitor(diag=DIAG), load_scenario("paper"), 0, run_args(tmp_path, "wall", duration=0.5), 4.0)
    arrays, _ = s["_arrays"]
    assert s["ticks"] == arrays.size == 500 and arrays.ticks[-1] == 499
    assert s["mse"] == [None, None] or all(v != v for v in s["mse"])   # no paper instant in [0, 0.5 s)
    full = summarize_run(FakeMonitor(diag=DIAG), load_scenario("paper"), 0, run_args(tmp_path, "wall"), 4.0)
    assert full["ticks"] == 2000    # 2 s: ticks 0-1999 of the 2001 seen
