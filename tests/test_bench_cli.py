"""The command lines of the benches and tools read alike (dualarm_sim.cli).

Each ``--help`` ends with two or three examples, in the console script's name where the
command has one (``dualarm-bench``) and as ``python -m`` where it has none, and shows the
defaults; the benches take ``-o/--output DIR`` (default: a new ``out/bench/<date>_<time>``)
and print that directory last; bad
input is one line naming the option, its value and the allowed range. No speed is
asserted anywhere here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
#: module (and verb) -> the console script a pip install has for it
SCRIPTS = {target.split(":")[0]: name
           for name, target in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"].items()}

COMMANDS = [
    ["dualarm_sim.experiments.reproduce"], ["dualarm_sim.bench"], ["dualarm_ros.bench"],
    ["dualarm_ros.bench", "--lockstep"], ["benchmarks.late_ticks"],
    ["benchmarks.bench_publish"], ["dualarm_ros.perf.loop_floor"],
    ["dualarm_ros.perf.naive_baseline"], ["dualarm_ros.topic"], ["dualarm_ros.topic", "echo"],
    ["dualarm_ros.topic", "hz"], ["dualarm_ros.topic", "list"],
]


def run(module, *args, cwd=ROOT, timeout=300):
    return subprocess.run([sys.executable, "-m", *module, *args], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout)


@pytest.mark.parametrize("command", COMMANDS, ids=[" ".join(c) for c in COMMANDS])
def test_help_ends_with_two_or_three_examples(command):
    r = run(command, "--help", timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.rstrip().splitlines()
    assert "Examples:" in lines, r.stdout
    examples = lines[lines.index("Examples:") + 1:]
    assert 2 <= len(examples) <= 3
    module = command[0]
    script = SCRIPTS.get(module) or SCRIPTS.get(module + ".cli")
    prog = " ".join([script, *command[1:]]) if script else "python -m " + " ".join(command)
    assert all(e.startswith("  " + prog) for e in examples), examples


@pytest.mark.parametrize("command", [["dualarm_sim.bench"], ["dualarm_ros.bench"],
                                     ["dualarm_ros.bench", "--lockstep"]])
def test_benches_take_output_with_a_default(command):
    text = " ".join(run(command, "--help", timeout=120).stdout.split())
    assert "-o DIR, --output DIR" in text and "(default: a new directory out/bench/<date>_<time>" in text
    assert "out/bench/latest names the newest" in text and "--overwrite" in text


def test_sim_bench_writes_its_figures_and_says_where(tmp_path):
    r = run(["dualarm_sim.bench"], "--duration", "0.05", "--repeat", "1", "-o", str(tmp_path / "b"))
    assert r.returncode == 0, r.stderr
    assert r.stdout.rstrip().splitlines()[-1] == f"bench: outputs in {(tmp_path / 'b').resolve()}"
    figures = json.loads((tmp_path / "b" / "sim.json").read_text())
    assert figures["scenario"] == "paper" and len(figures["runs_wall_time_s"]) == 1
    # each engine's plant cost and offline real-time factor, side by side (figures, not asserted)
    engines = figures["engines"]
    assert set(engines) == {"analytic", "mujoco"} and engines["analytic"]["plant_us_per_ms"] > 0.0
    assert "plant_us_per_ms" in engines["mujoco"] or "pip install 'dualarm[mujoco]'" in engines["mujoco"]["unavailable"]
    assert [line.split()[0] for line in r.stdout.splitlines() if " us " in line and "x real time" in line] == \
        ["analytic", "mujoco"] or "unavailable" in engines["mujoco"]


@pytest.mark.parametrize("command, args, line", [
    (["dualarm_sim.bench"], ["--duration", "0"], "sim.duration = 0.0 is out of range: allowed (0, 3600] s"),
    (["dualarm_sim.bench"], ["--repeat", "0"], "--repeat = 0 is out of range: allowed >= 1"),
    (["dualarm_ros.bench"], ["--duration", "-1"], "-1.0 s is out of range: allowed [1, 3600] s (a p99.9 of the "
                                                  "1 kHz loop's periods needs 1000 of them)"),
    (["dualarm_ros.bench"], ["--duration", "0.5"], "0.5 s is out of range: allowed [1, 3600] s"),
    (["dualarm_ros.bench", "--lockstep"], ["--repeat", "0"], "--repeat = 0 is out of range: allowed >= 1"),
])
def test_bad_bench_input_is_one_line(command, args, line):
    r = run(command, *args, timeout=120)
    assert r.returncode == 2
    assert line in r.stderr and "Traceback" not in r.stderr


def test_sim_bench_unknown_scenario_names_the_bundled_ones():
    r = run(["dualarm_sim.bench"], "--scenario", "nope", "--duration", "0.05")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "nope" in r.stderr and "paper" in r.stderr


def test_a_run_that_reached_its_end_is_measured_whatever_its_verdict(tmp_path):
    """bench measures a collapsed run (its holds are figures of the table) and stops only on
    a run that did not reach its end or wrote no summary."""
    from dualarm_ros.perf.bench import completed_verdict

    f = tmp_path / "summary.json"
    assert completed_verdict(f, 1.0) is None  # no summary
    f.write_text(json.dumps({"plant_time_reached_s": 1.0, "verdict_line": "run_all: outputs in X; ERROR: 1 error"}))
    assert completed_verdict(f, 1.0) == "run_all: outputs in X; ERROR: 1 error"
    f.write_text(json.dumps({"plant_time_reached_s": 0.4, "verdict_line": "run_all: ...; ERROR: no progress"}))
    assert completed_verdict(f, 1.0) is None
    f.write_text("{not json")
    assert completed_verdict(f, 1.0) is None
