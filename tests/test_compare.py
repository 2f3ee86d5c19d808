"""Several runs side by side: analyze BAG1 BAG2 gives a column per run, named after each
run's scenario and overrides, and the figures overlaid."""

import json
import subprocess
import sys

import pytest

from dualarm_sim.recordings import bag_metadata
from dualarm_sim.recordings.metadata import run_info

pytestmark = pytest.mark.ros
PY = sys.executable


def _run(env, *args, timeout=300):
    out = subprocess.run([PY, "-m", *args], env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def test_two_bags_compared_with_a_column_each(ros_env, tmp_path, monkeypatch):
    bags = {"a": [], "b": ["--set", "controller.K_I=2.0"]}
    for name, extra in bags.items():
        _run(ros_env, "dualarm_ros.run_all", "--clock", "sim", "--duration", "1.5", "--no-viz",
             "--record", str(tmp_path / name), "-o", str(tmp_path / f"run_{name}"), *extra)
    # run_all (make run) writes the run's figures beside its summary, and says so
    run_a = tmp_path / "run_a"
    files = json.loads((run_a / "summary.json").read_text())["outputs"]["files"]
    assert files == ["summary.json", "run.npz", "fig3_position_tracking.png", "fig4_tracking_error.png",
                     "fig5_internal_force_error_arm1.png", "fig6_internal_force_error_arm2.png"]
    assert all((run_a / name).stat().st_size > 10_000 for name in files[2:])
    # analyze's figures of a recorded run (its own main): nothing over the data or another
    # label, and the caption names the recording's scenario, its gains, its clock and the bag
    from dualarm_ros.analyze import main as analyze_main
    from figure_check import check_every_savefig

    saved = check_every_savefig(monkeypatch, caption=("scenario paper;", "run a (paper; sim clock);", "K_I = 5",
                                                      "clock: sim clock (recorded), dt 1 ms"))
    assert analyze_main([str(tmp_path / "a"), "--no-csv", "-o", str(tmp_path / "checked")]) == 0
    assert len(saved) == 4
    # run_all's record in each bag's metadata names the run
    assert run_info(bag_metadata(tmp_path / "b")) == {"scenario": "paper", "set": ["controller.K_I=2.0"], "params_file": None,
                                           "clock": "sim", "duration_s": 1.5}
    out = _run(ros_env, "dualarm_ros.analyze", str(tmp_path / "a"), str(tmp_path / "b"), "-o", str(tmp_path / "cmp"))
    assert "analyze: compared 2 runs" in out.stdout
    table = json.loads((tmp_path / "cmp" / "compare.json").read_text())["runs"]
    assert list(table) == ["a (paper; sim clock)", "b (paper; controller.K_I=2.0; sim clock)"]
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "| `a (paper; sim clock)` | `b (paper; controller.K_I=2.0; sim clock)` |" in md
    assert {p.name for p in (tmp_path / "cmp").glob("fig*.png")} >= {"fig3_position_tracking.png",
                                                                     "fig4_tracking_error.png"}
    # each column is that bag analysed alone
    for name, label in zip(bags, table):
        _run(ros_env, "dualarm_ros.analyze", str(tmp_path / name), "-o", str(tmp_path / f"one_{name}"),
             "--no-figures", "--no-csv")
        alone = json.loads((tmp_path / f"one_{name}" / "summary.json").read_text())
        assert table[label]["mse"] == alone["mse"] and table[label]["ticks"] == alone["ticks"] == 1500
    # a live run's outputs (run_all --output) and the same run offline (dualarm_sim.run) beside its bag: on
    # the sim clock the graph computes what the library does, so the three columns agree
    sim = subprocess.run([PY, "-m", "dualarm_sim.run", "--duration", "1.5", "--no-figures", "-o", str(tmp_path / "sim")],
                         capture_output=True, text=True, timeout=300)
    assert sim.returncode == 0, sim.stderr
    out = _run(ros_env, "dualarm_ros.analyze", str(tmp_path / "sim"), str(tmp_path / "run_a"), str(tmp_path / "a"),
               "-o", str(tmp_path / "cmp3"))
    mixed = json.loads((tmp_path / "cmp3" / "compare.json").read_text())
    assert mixed["kinds"] == ["offline", "run_all", "bag"]
    assert list(mixed["runs"]) == ["sim (paper; sim.duration=1.5; offline)", "run_a (paper; sim clock)",
                                   "a (paper; sim clock)"]
    offline, live, bag = mixed["runs"].values()
    assert offline["ticks"] == live["ticks"] == bag["ticks"] == 1500
    for key in ("mse", "rmse_m", "internal_force_error_rms_N", "effort_rms_Nm"):
        assert live[key] == pytest.approx(offline[key], rel=1e-9) and bag[key] == pytest.approx(offline[key], rel=1e-9)
    assert (tmp_path / "cmp3" / "fig3_position_tracking.png").exists()
    # the gain changed what the controller did
    assert table[list(table)[0]]["internal_force_error_rms_N"] != table[list(table)[1]]["internal_force_error_rms_N"]
