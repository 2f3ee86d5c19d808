"""What every command shares (dualarm_sim.cli), held through the real commands.

- The output policy: without ``-o`` each run writes a new ``out/<command>/<date>_<time>``
  and ``out/<command>/latest`` names the newest; an ``-o DIR`` that holds files is refused
  in one line (exit 2) before any work, and nothing in it changes, unless ``--overwrite``.
- ``--duration``: checked by the schema's ``sim.duration``, ``(0, 3600] s``, at parse time
  for every command that takes it (no graph starts); 0.001, 0.5, 1 and 1.001 s run to the
  end, and a figure such a short run cannot have is printed as absent with its reason.
- A reader of stdout that goes away (``| head``) costs no traceback and no output file.
- ``--scenario`` alone lists the bundled scenarios.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FAST_RUN = ["--duration", "0.01"]

#: Every command that takes --duration (its module and, for a verb, the verb).
DURATION_COMMANDS = [
    ["dualarm_sim.run"], ["dualarm_sim.experiments.reproduce"], ["dualarm_sim.bench"], ["dualarm_sim.experiments.crosscheck"],
    ["dualarm_sim.experiments.on_mujoco"], ["dualarm_ros.run_all"], ["dualarm_ros.bench"], ["dualarm_ros.bench", "--lockstep"],
    ["dualarm_ros.perf.naive_baseline"], ["benchmarks.bench_publish"], ["benchmarks.late_ticks"],
    ["benchmarks.foxglove_client"], ["dualarm_ros.perf.loop_floor"], ["benchmarks.play_timing"],
]
#: The commands whose figures need at least 1 s of wall-clock loop (percentiles of 1 kHz
#: periods): their range is [1, 3600] s, the schema's (0, 3600] s for the others.
AT_LEAST_1_S = {"dualarm_ros.bench", "dualarm_ros.perf.naive_baseline", "benchmarks.bench_publish",
                "dualarm_ros.perf.loop_floor", "benchmarks.play_timing"}


def allowed(command) -> str:
    wall = command[0] in AT_LEAST_1_S and "--lockstep" not in command   # --lockstep: the sim clock
    return "allowed [1, 3600] s" if wall else "allowed (0, 3600] s"
#: Commands with -o DIR, and arguments that make a run of them cheap.
OUTPUT_COMMANDS = [
    (["dualarm_sim.run"], FAST_RUN), (["dualarm_sim.experiments.reproduce"], FAST_RUN + ["--jobs", "1"]),
    (["dualarm_sim.bench"], FAST_RUN + ["--repeat", "1"]), (["dualarm_sim.experiments.crosscheck"], FAST_RUN),
    (["dualarm_sim.experiments.on_mujoco"], FAST_RUN), (["dualarm_sim.export"], ["mjcf"]),
    (["dualarm_ros.run_all"], ["--clock", "sim", "--duration", "0.01"]),
    (["dualarm_ros.bench"], ["--duration", "1"]), (["dualarm_ros.bench", "--lockstep"], FAST_RUN),
    (["dualarm_ros.foxglove.layout"], []), (["dualarm_sim.replay"], ["no_such_bag"]),
    (["benchmarks.late_ticks"], FAST_RUN), (["benchmarks.play_timing"], ["--runs", "1"]),
]


def run(command, *args, cwd=ROOT, timeout=600, env=None):
    return subprocess.run([sys.executable, "-m", *command, *map(str, args)], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout, env=env)


def _ids(commands):
    return [" ".join(c if isinstance(c[0], str) else c[0]) for c in commands]


# --------------------------------------------------------------------------- output policy


def test_each_run_gets_a_new_directory_and_latest_names_the_newest(tmp_path):
    """Two runs without -o: two directories under out/sim/, the first's files kept."""
    first = run(["dualarm_sim.run"], *FAST_RUN, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    a = (tmp_path / "out" / "sim" / "latest").resolve()
    before = {p.name: p.read_bytes() for p in a.iterdir()}
    assert {"result.npz", "summary.json"} <= set(before)
    second = run(["dualarm_sim.run"], "--duration", "0.02", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    b = (tmp_path / "out" / "sim" / "latest").resolve()
    assert a != b and a.parent == b.parent == tmp_path / "out" / "sim"
    assert {p.name: p.read_bytes() for p in a.iterdir()} == before          # nothing of run 1 lost
    assert json.loads((b / "summary.json").read_text())["duration_s"] == pytest.approx(0.02)
    assert second.stdout.rstrip().splitlines()[-1] == f"run: outputs in {b}"
    assert sorted(p.name for p in (tmp_path / "out" / "sim").iterdir()) == sorted([a.name, b.name, "latest"])


def test_a_refused_run_leaves_no_directory_and_latest_as_it_was(tmp_path):
    ok = run(["dualarm_sim.run"], *FAST_RUN, cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    latest = tmp_path / "out" / "sim" / "latest"
    was = os.readlink(latest)
    bad = run(["dualarm_sim.run"], "--set", "controller.K_I=-3", *FAST_RUN, cwd=tmp_path)
    assert bad.returncode != 0 and "controller.K_I = -3" in bad.stderr and "Traceback" not in bad.stderr
    assert os.readlink(latest) == was
    assert sorted(p.name for p in latest.parent.iterdir()) == sorted([was, "latest"])


@pytest.mark.parametrize("command, args", OUTPUT_COMMANDS, ids=_ids(OUTPUT_COMMANDS))
def test_a_non_empty_output_directory_is_refused_before_any_work(command, args, tmp_path):
    """The same for every command: one line naming DIR and --overwrite, exit 2, DIR unchanged."""
    out = tmp_path / "earlier"
    out.mkdir()
    (out / "summary.json").write_text("{\"an\": \"earlier run\"}\n")
    r = run(command, *args, "-o", out, timeout=120)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--output {out}: holds 1 entry (summary.json) of an earlier run" in lines[0], lines
    assert "--overwrite" in lines[0] and "Traceback" not in r.stderr
    assert [p.name for p in out.iterdir()] == ["summary.json"]
    assert (out / "summary.json").read_text() == "{\"an\": \"earlier run\"}\n"


@pytest.mark.parametrize("command, args", OUTPUT_COMMANDS[:6], ids=_ids(OUTPUT_COMMANDS[:6]))
def test_overwrite_writes_into_a_non_empty_directory_and_a_file_is_refused(command, args, tmp_path):
    out = tmp_path / "earlier"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    r = run(command, *args, "-o", out, "--overwrite")
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "notes.txt").read_text() == "mine\n" and len(list(out.iterdir())) > 1
    assert str(out.resolve()) in r.stdout.rstrip().splitlines()[-1], r.stdout[-500:]   # the last line says where
    file = tmp_path / "a_file"
    file.write_text("x")
    refused = run(command, *args, "-o", file, timeout=120)
    assert refused.returncode == 2 and f"--output {file}: is a file" in refused.stderr, refused.stderr


def test_analyze_follows_the_same_policy(tmp_path):
    sim = tmp_path / "sim"
    assert run(["dualarm_sim.run"], *FAST_RUN, "-o", sim).returncode == 0
    first = run(["dualarm_ros.analyze"], sim, cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    a = (tmp_path / "out" / "analyze" / "latest").resolve()
    assert a.is_dir() and any(a.iterdir())
    refused = run(["dualarm_ros.analyze"], sim, "-o", a, timeout=120)
    assert refused.returncode == 2 and "of an earlier run" in refused.stderr and "--overwrite" in refused.stderr


# --------------------------------------------------------------------------- duration


@pytest.mark.parametrize("command", DURATION_COMMANDS, ids=_ids(DURATION_COMMANDS))
@pytest.mark.parametrize("value, shown", [("0", "0.0"), ("-3", "-3.0"), ("3600.5", "3600.5"), ("nan", "nan"),
                                          ("inf", "inf")])
def test_a_duration_out_of_the_schemas_range_is_one_line_before_anything_starts(command, value, shown, tmp_path):
    r = run(command, "--duration", value, "-o", tmp_path / "o", timeout=120)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert "--duration" in r.stderr and allowed(command) in r.stderr and shown in r.stderr, r.stderr
    assert not (tmp_path / "o").exists() and r.stdout == ""


@pytest.mark.parametrize("command", DURATION_COMMANDS, ids=_ids(DURATION_COMMANDS))
def test_a_duration_that_is_not_a_number_is_one_line(command):
    r = run(command, "--duration", "ten", timeout=120)
    assert r.returncode == 2 and f"'ten' is not a number of seconds: {allowed(command)}" in r.stderr, r.stderr


@pytest.mark.parametrize("duration", ["0.001", "0.5", "1", "1.001"])
def test_run_prints_a_figure_a_short_run_cannot_have_as_absent(duration, tmp_path):
    r = run(["dualarm_sim.run"], "--duration", duration, "-o", tmp_path / "o")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-3000:]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    if float(duration) <= 1.0:      # the paper's first instant is t = 1 s; the tick at 1 s is past a 1 s run
        assert "MSE x1, x2        absent: no paper instant (t = 1, 4, ..., 28 s) in a" in r.stdout, r.stdout
        assert "F_I error RMS/max absent: no tick from t = 1 s on in a" in r.stdout, r.stdout
        assert summary["mse"] == [None, None]
    else:
        assert "absent" not in r.stdout and all(v > 0 for v in summary["mse"]), r.stdout
    # settled: |e| held inside the 6 mm band for 0.5 s after its last exit (about 0.43 s in);
    # a run shorter than that cannot say it settled, by 0 or otherwise
    settles = float(duration) >= 1.0
    assert ("settling x1, x2   absent: a " in r.stdout) == (not settles), r.stdout
    assert (None in summary["settling_time_s"]) == (not settles), summary["settling_time_s"]
    if not settles:
        assert "too short to know it stays inside" in r.stdout and "0, 0 s" not in r.stdout
    assert (tmp_path / "o" / "fig3_position_tracking.png").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("command, extra", [(["dualarm_sim.experiments.reproduce"], ["--jobs", "1"]),
                                            (["dualarm_sim.bench"], ["--repeat", "1"]),
                                            (["dualarm_sim.experiments.crosscheck"], []), (["dualarm_sim.experiments.on_mujoco"], [])],
                         ids=["reproduce", "bench", "crosscheck", "on_mujoco"])
@pytest.mark.parametrize("duration", ["0.001", "0.5", "1", "1.001"])
def test_each_offline_command_runs_a_short_duration_to_the_end(command, extra, duration, tmp_path):
    if command[0] in ("dualarm_sim.experiments.crosscheck", "dualarm_sim.experiments.on_mujoco"):
        pytest.importorskip("mujoco")
    r = run(command, "--duration", duration, *extra, "-o", tmp_path / "o")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert r.stdout.rstrip().splitlines()[-1].endswith(f"outputs in {(tmp_path / 'o').resolve()}")
    if command[0] == "dualarm_sim.experiments.reproduce":
        text = (tmp_path / "o" / "summary.md").read_text()
        said = "mse absent: no paper instant (t = 1, 4, ..., 28 s) in a" in text
        assert said == (float(duration) <= 1.0), text[-2000:]


# --------------------------------------------------------------------------- stdout, --scenario


@pytest.mark.parametrize("command, args, files", [
    (["dualarm_sim.run"], FAST_RUN, {"result.npz", "summary.json", "fig3_position_tracking.png"}),
    (["dualarm_sim.experiments.reproduce"], FAST_RUN + ["--jobs", "1"], {"summary.json", "summary.md"}),
    (["dualarm_ros.analyze"], ["SIM"], {"compare.md", "fig3_position_tracking.png"}),
], ids=["run", "reproduce", "analyze"])
def test_a_reader_that_goes_away_costs_no_traceback_and_no_file(command, args, files, tmp_path):
    """``dualarm-sim | head -1``: the command still writes every file and exits 0."""
    if "SIM" in args:
        assert run(["dualarm_sim.run"], *FAST_RUN, "-o", tmp_path / "sim").returncode == 0
        args = [str(tmp_path / "sim") if a == "SIM" else a for a in args]
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", *command, *args, "-o", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(300) == 0, err
    assert first and "Traceback" not in err and "BrokenPipe" not in err, err
    assert files <= {p.name for p in out.iterdir()}, sorted(p.name for p in out.iterdir())


def test_scenario_alone_lists_the_bundled_scenarios():
    r = run(["dualarm_sim.run"], "--scenario", timeout=120)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("bundled scenarios")
    names = [line.split()[0] for line in lines[1:]]
    assert "paper" in names and "three_arms" in names
    assert sorted(p.stem for p in (ROOT / "config" / "scenarios").glob("*.yaml")) == sorted(names)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("duration", ["0.001", "0.5", "1", "1.001"])
def test_run_all_runs_a_short_duration_on_the_sim_clock_and_says_what_it_lacks(duration, ros_env, tmp_path):
    r = run(["dualarm_ros.run_all"], "--clock", "sim", "--duration", duration, "-o", tmp_path / "o", env=ros_env)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stdout[-3000:] + r.stderr[-3000:]
    assert r.stdout.rstrip().splitlines()[-1].startswith(f"run_all: outputs in {(tmp_path / 'o').resolve()}; OK: "
                                                         f"{float(duration):g} s on the sim clock")
    absent = "    mse                                  absent: no paper instant (t = 1, 4, ..., 28 s) in a"
    assert (absent in r.stdout) == (float(duration) <= 1.0), r.stdout[-3000:]
    settling = "    settling_time_s                      absent: a "
    assert (settling in r.stdout) == (float(duration) < 1.0), r.stdout[-3000:]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text(), parse_constant=_not_json)
    assert summary["duration_s"] == pytest.approx(float(duration))
    assert (summary["mse"] == [None, None]) == (float(duration) <= 1.0), summary["mse"]  # absent: null


def _not_json(name):
    raise AssertionError(f"summary.json holds {name}, which JSON has not (a browser's JSON.parse refuses the file)")


def test_the_readme_states_the_policy_the_commands_follow():
    from dualarm_sim import cli

    text = " ".join((ROOT / "README.md").read_text().split())
    assert f"`{cli.OUTPUT_ROOT}/<command>/<date>_<time>`" in text and f"`{cli.OUTPUT_ROOT}/<command>/{cli.LATEST}`" in text
    assert "`-o DIR` must be new or empty unless `--overwrite`" in text


def _scripts():
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    return sorted((name, target.split(":")[0].removesuffix(".cli")) for name, target in scripts.items())


@pytest.mark.parametrize("script, module", _scripts(), ids=[s for s, _ in _scripts()])
def test_help_examples_use_the_console_scripts_name(script, module):
    """A pip user has the scripts: the usage line and the first example name the script,
    every example one of the project's scripts (``dualarm-sim ...`` then ``dualarm-analyze``)."""
    r = run([module], "--help", timeout=120)
    if r.returncode == 0 and not r.stdout:  # a module without a __main__ guard: its package runs it
        r = run([module.rsplit(".", 1)[0]], "--help", timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: {script} "), r.stdout[:200]
    lines = r.stdout.rstrip().splitlines()
    examples = lines[lines.index("Examples:") + 1:]
    names = {s for s, _ in _scripts()}
    assert examples and examples[0].split()[0] == script, examples
    assert all(e.split()[0] in names for e in examples), examples


@pytest.mark.parametrize("duration", ["0.5", "1.001"])
def test_analyze_says_why_a_short_runs_figures_are_absent(duration, tmp_path):
    sim = tmp_path / "sim"
    assert run(["dualarm_sim.run"], "--duration", duration, "-o", sim).returncode == 0
    r = run(["dualarm_ros.analyze"], sim, "-o", tmp_path / "an")
    assert r.returncode == 0, r.stderr[-3000:]
    text = (tmp_path / "an" / "compare.md").read_text()
    said = f"mse absent: no paper instant (t = 1, 4, ..., 28 s) in a {float(duration):g} s run" in text
    assert said == (duration == "0.5"), text


@pytest.mark.parametrize("command, args", [
    (["dualarm_sim.run"], ["--scenario"]), (["dualarm_sim.export"], ["mjcf", "-o", "OUT"]),
    (["dualarm_ros.foxglove.layout"], ["-o", "OUT"]), (["dualarm_sim.bench"], ["--duration", "0.05", "--repeat", "1", "-o", "OUT"]),
    (["dualarm_sim.experiments.crosscheck"], ["--duration", "0.01", "-o", "OUT"]),
    (["benchmarks.recorder_cpu"], ["--help"]), (["dualarm_ros.bench"], ["--help"]),
], ids=["scenario-list", "export", "layout", "bench", "crosscheck", "recorder_cpu-help", "dualarm-bench-help"])
def test_any_command_whose_reader_went_away_before_it_wrote_ends_well(command, args, tmp_path):
    """The reader of stdout gone before the first write (``cmd | true``): exit 0, no traceback."""
    args = [str(tmp_path / "o") if a == "OUT" else a for a in args]
    proc = subprocess.Popen([sys.executable, "-m", *command, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(300) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
