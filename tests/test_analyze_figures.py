"""analyze's figures carry the caption every figure set has (scenario, the controller's
gains, the clock, the run shown), and nothing overlaps it: through ``analyze``'s own
``main``, with every figure it saves checked (tests/figure_check.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from figure_check import check_every_savefig

ROOT = Path(__file__).resolve().parents[1]


def sim_run(out: Path, *args) -> Path:
    r = subprocess.run([sys.executable, "-m", "dualarm_sim.run", "--duration", "1.5", "--no-figures", *args,
                        "-o", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


def test_analyze_of_one_run_captions_its_scenario_gains_clock_and_run(tmp_path, monkeypatch):
    from dualarm_ros.analyze import main

    run = sim_run(tmp_path / "one")
    saved = check_every_savefig(monkeypatch, caption=(
        "scenario paper;", "run one (paper; sim.duration=1.5; offline);", "k_d = 50", "K_I = 5",
        "clock: offline simulation, dt 1 ms"))
    assert main([str(run), "-o", str(tmp_path / "an")]) == 0
    assert len(saved) == 4 and all(Path(p).is_file() for p in saved)


def test_analyze_of_two_runs_names_both_and_the_gains_only_when_they_agree(tmp_path, monkeypatch):
    from dualarm_ros.analyze import main

    a, b = sim_run(tmp_path / "a"), sim_run(tmp_path / "b", "--set", "controller.K_I=2")
    saved = check_every_savefig(monkeypatch, caption=(
        "scenario paper;", "run a (paper; sim.duration=1.5; offline); b (paper; controller.K_I=2, sim.duration=1.5; "
        "offline);", "clock: offline simulation"), not_in_caption=("K_I =",))   # K_I differs: the legend says it
    assert main([str(a), str(b), "-o", str(tmp_path / "an")]) == 0
    assert len(saved) == 4
