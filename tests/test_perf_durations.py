"""The perf tools at 0.001, 0.5, 1 and 1.001 s, through the real commands.

Each either runs and prints every figure it cannot have as absent with the reason (no
traceback, no NaN or inf printed as a number), or refuses a duration it cannot honour in
one line that names the value and the allowed range (exit 2) before anything starts. The
wall-clock tools of the 1 kHz loop need 1 s (a p99.9 of 1000 periods); the sim clock's
lockstep, late_ticks (counts of late ticks) and the Foxglove client run any duration. Outputs are judged (figures present or
absent, exit codes), never speed.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DURATIONS = ("0.001", "0.5", "1", "1.001")
NUMBER_NAN = re.compile(r"(?<![\w/])(nan|inf)(?![\w/])", re.I)

pytestmark = pytest.mark.slow


def run(command, *args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", *command, *map(str, args)], cwd=ROOT, text=True,
                          capture_output=True, timeout=timeout, env=env)


def refused(r, duration: str, allowed: str = "allowed [1, 3600] s") -> None:
    assert r.returncode == 2 and r.stdout == "", r.stdout[-2000:] + r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"{float(duration)} s is out of range: {allowed}" in lines[0] and "--" in lines[0], lines


def ran(r) -> str:
    """The run's stdout, once it ended well: exit 0, no traceback, no NaN/inf as a figure."""
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "ZeroDivision" not in r.stderr, r.stderr[-3000:]
    assert not NUMBER_NAN.search(r.stdout), NUMBER_NAN.search(r.stdout).group(0) + "\n" + r.stdout[-3000:]
    return r.stdout


def short(duration: str) -> bool:
    return float(duration) < 1.0


# --------------------------------------------------------------------------- the graph's benches


def _cells(out: str, row: str, columns: int) -> list[str]:
    """The cells of a row of the bench's table (a 36-character name, then 18 a column)."""
    line = next(ln for ln in out.splitlines() if ln.startswith("  " + row))
    return [line[36 + 18 * i: 36 + 18 * (i + 1)].strip() for i in range(columns)]


def test_bench_refuses_under_1_s_and_says_why_a_1_s_runs_figures_are_absent(ros_env, tmp_path):
    for d in DURATIONS:
        r = run(["dualarm_ros.bench"], "--duration", d, "-o", tmp_path / d, env=ros_env, timeout=600)
        if short(d):
            refused(r, d)
            assert not (tmp_path / d).exists()
            continue
        out = ran(r)
        header = next(ln for ln in out.splitlines() if "compose+rt" in ln and "naive baseline" in ln)
        assert header.split() == ["compose+rt", "processes+rt", "naive", "baseline", "plain", "loop", "alone"]
        for name in ("compose+rt", "processes+rt"):
            mse = _cells(out, "MSE x1", 4)[0 if name == "compose+rt" else 1]
            said = f"  n/a of {name}: mse absent: no paper instant (t = 1, 4, ..., 28 s) in a {float(d):g} s run"
            assert (mse == "n/a") == (said in out), (mse, out[-3000:])   # (a wall-clock run may pass its end)
        late = _cells(out, "  commanded in time, late (N)", 4)
        for name, cell in zip(("compose+rt", "processes+rt"), late):
            said = f"  n/a of {name}: internal_force_error_late_rms_N absent: no late or held tick from t = 1 s on"
            assert cell.endswith("n/a") == (said in out), (cell, out[-3000:])
        ratios = out[out.index("ratios against the naive baseline"):].splitlines()[1:5]
        assert [ln.split()[0] for ln in ratios] == ["tick_ratio", "period_p99", "period_max", "latency_p99"]
        assert all(re.fullmatch(r"\d+\.\d\d", ln.split()[1]) or "absent: " in ln for ln in ratios), ratios
        assert out.rstrip().splitlines()[-1] == f"bench: outputs in {(tmp_path / d).resolve()}"


def test_lockstep_runs_every_duration_and_prints_a_figure_it_cannot_have_as_absent(ros_env, tmp_path):
    for d in DURATIONS:
        check = ["--check"] if d in ("0.5", "1.001") else []
        r = run(["dualarm_ros.bench"], "--lockstep", "--duration", d, "--repeat", "1", "--variant",
                "processes+record", *check, "-o", tmp_path / d, env=ros_env)
        out = ran(r)
        table = out[out.index("lockstep, "):]
        row = next(ln for ln in table.splitlines() if ln.startswith("  processes+record"))
        reasons = [ln[4:] for ln in table.splitlines() if ln.startswith("  - ")]
        steps = row.split()[6]
        if d == "0.001":  # one step: no rate, and a run far under the 1 s a CPU share needs
            assert steps == "-" and any(re.fullmatch(r"steps/s absent: \d steps? in a run, fewer than the 100 a rate "
                                                     r"needs", x) for x in reasons), (row, reasons)
            assert row.rstrip().endswith("CPU us/step: -") and any(x.startswith("CPU us/step absent: a run of")
                                                                     for x in reasons), (row, reasons)
        else:
            assert re.fullmatch(r"\d+", steps), row
        cpu_absent = any(x.startswith("CPU us/step absent") for x in reasons)
        assert cpu_absent == row.rstrip().endswith("CPU us/step: -"), (row, reasons)
        if check:   # the lockstep is exact: a figure, never NaN
            assert re.fullmatch(r"\d\.\de[-+]\d\d", row.split()[8]), row
        else:
            assert row.split()[8] == "-" and "max err m absent: --check not given (no offline run to compare with)" \
                in reasons, (row, reasons)
        assert out.rstrip().splitlines()[-1] == f"bench --lockstep: outputs in {(tmp_path / d).resolve()}"


@pytest.mark.parametrize("command, extra, says", [
    (["dualarm_ros.perf.naive_baseline"], [], "period error p50/p99/p999/max (ms)"),
    (["dualarm_ros.perf.loop_floor"], ["--spin"], "period error (ms)    p50 "),
    (["benchmarks.bench_publish"], [], "publish at 1 kHz, depth 300"),
], ids=["naive_baseline", "loop_floor", "bench_publish"])
def test_a_wall_clock_loop_tool_refuses_under_1_s_and_runs_from_1_s(command, extra, says, ros_env):
    for d in DURATIONS:
        r = run(command, "--duration", d, *extra, env=ros_env, timeout=120)
        if short(d):
            refused(r, d)
        else:
            assert says in ran(r), r.stdout[-2000:]


def test_late_ticks_traces_every_duration(ros_env, tmp_path):
    """Its figures are counts of late ticks and their causes: any run has them."""
    for d in DURATIONS:
        r = run(["benchmarks.late_ticks"], "--duration", d, "-o", tmp_path / d, env=ros_env, timeout=300)
        if r.returncode != 0 and "late_ticks: no tracefs" in r.stderr:
            pytest.skip(r.stderr.strip())   # its one line: not root, or a kernel without ftrace
        out = ran(r)
        assert re.search(r"^late_ticks: \d+ of \d+ plant ticks started more than 1 ms late, in \d+ episodes", out, re.M)
        assert "  late ticks by cause: " in out and "late_ticks.json in" in out, out[-2000:]


def test_play_timing_refuses_a_bag_under_1_s_and_plays_a_1_s_one(ros_env, tmp_path):
    for d in DURATIONS:
        r = run(["benchmarks.play_timing"], "--duration", d, "--runs", "1", "-o", tmp_path / d, env=ros_env,
                timeout=300)
        if short(d):
            refused(r, d)
            assert not (tmp_path / d).exists()
        else:
            out = ran(r)
            assert f"recording a {float(d):g} s sim-clock bag" in out and "play_timing: worst p99 " in out, out


def test_recorder_cpu_refuses_a_window_under_1_s_and_measures_a_1_s_one(ros_env, tmp_path):
    for d in DURATIONS:
        r = run(["benchmarks.recorder_cpu"], "--window", d, "--warm-up", "0", "--runs", "1", "--quiet-wait", "0",
                env=ros_env, timeout=300)
        if short(d):
            refused(r, d)
            assert "--window" in r.stderr and "10 ms ticks" in r.stderr
        else:
            out = ran(r)
            assert re.search(r"^run 1: recorder \d+\.\d % of one core", out, re.M), out
            assert "recorder CPU, median of 1: " in out, out


def test_foxglove_client_runs_every_duration_against_a_bridge(ros_env):
    bridge = subprocess.Popen([sys.executable, "-m", "dualarm_ros.foxglove", "--port", "0"], env=ros_env, cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        port = None
        for line in bridge.stdout:
            m = re.search(r"serving ws://localhost:(\d+)", line)
            if m:
                port = m.group(1)
                break
        assert port, "the bridge did not say where it serves"
        for d in DURATIONS:
            r = run(["benchmarks.foxglove_client"], "--url", f"ws://127.0.0.1:{port}", "--duration", d, env=ros_env,
                    timeout=120)
            assert re.fullmatch(r"foxglove_client: \d+ messages in \d+\.\d s, CPU \d+\.\d\d s",
                                ran(r).strip().splitlines()[-1]), r.stdout
    finally:
        bridge.send_signal(signal.SIGINT)
        try:
            bridge.wait(30)
        except subprocess.TimeoutExpired:
            bridge.kill()
            bridge.wait()


def test_run_all_on_the_wall_clock_runs_every_duration_and_prints_no_nan(ros_env, tmp_path):
    """``make run``'s command at 0.001-1.001 s: each ends with its verdict line; a figure it
    cannot have is absent with the reason (a 1 ms run: the nodes' reports had no sample)."""
    import json

    for d in DURATIONS:
        r = run(["dualarm_ros.run_all"], "--clock", "wall", "--duration", d, "-o", tmp_path / d, env=ros_env,
                timeout=300)
        assert "Traceback" not in r.stderr, r.stderr[-3000:]
        assert not NUMBER_NAN.search(r.stdout), NUMBER_NAN.search(r.stdout).group(0) + "\n" + r.stdout[-3000:]
        last = r.stdout.rstrip().splitlines()[-1]
        assert last.startswith(f"run_all: outputs in {(tmp_path / d).resolve()}; "), last
        # a loaded machine may end a wall-clock run in WARN or ERROR: the verdict says which, the code follows it
        assert (r.returncode == 0) == (last.split("; ", 1)[1].split(":")[0] in ("OK", "WARN")), (r.returncode, last)
        assert json.loads((tmp_path / d / "summary.json").read_text())["duration_s"] == pytest.approx(float(d))
        assert ("    settling_time_s                      absent: a " in r.stdout) == short(d), r.stdout[-3000:]
