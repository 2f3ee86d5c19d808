"""An offline run on disk (dualarm_sim.analysis.runfile, python -m dualarm_sim.run): saved, read back
bit for bit, and compared beside other runs by analyze."""

import json
import subprocess
import sys

import numpy as np
import pytest

from dualarm_sim.errors import DualarmError, SimulationDiverged
from dualarm_sim.params.scenario import load_scenario
from dualarm_sim.analysis.runfile import ARRAYS, is_result, load_result, save_result
from dualarm_sim.simulation.simulator import simulate

PY = sys.executable


def _sim(*args):
    return subprocess.run([PY, "-m", "dualarm_sim.run", *args], capture_output=True, text=True, timeout=300)


def test_a_saved_result_reads_back_exactly(tmp_path):
    sc = load_scenario("paper").with_overrides({"sim.duration": 0.2, "controller.K_I": 2.0})
    res = simulate(sc)
    save_result(res, tmp_path / "r", scenario="paper", overrides=["controller.K_I=2.0"])
    back = load_result(tmp_path / "r" / "result.npz")
    assert back.scenario == sc and back.scenario.controller.K_I == 2.0
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name), err_msg=name)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["overrides"] == ["controller.K_I=2.0"] and summary["ticks"] == 200
    assert not summary["diverged"] and summary["mse"] is not None


def test_a_diverged_run_is_saved_up_to_its_stop(tmp_path):
    sc = load_scenario("paper").with_overrides({"sim.duration": 1.0, "controller.internal_force": "paper",
                                                "controller.K_I": 5.0})
    with pytest.raises(SimulationDiverged) as err:
        simulate(sc)
    save_result(err.value.result, tmp_path / "d")
    back = load_result(tmp_path / "d")
    assert back.diverged and back.cause == err.value.cause and back.t.size == err.value.result.t.size < 1000


def test_other_files_are_not_taken_for_results(tmp_path):
    assert not is_result(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"format": "something else"}))
    assert not is_result(tmp_path)
    with pytest.raises(DualarmError, match="format = 'something else': allowed 'dualarm.sim_result/1'"):
        load_result(tmp_path)


def test_the_run_command_and_a_comparison_of_offline_runs(tmp_path):
    for name, extra in (("a", []), ("b", ["--set", "controller.K_I=2.0"])):
        out = _sim("--duration", "1.5", "-o", str(tmp_path / name), *extra)
        assert out.returncode == 0, out.stderr
        assert out.stdout.splitlines()[-1] == f"run: outputs in {tmp_path / name}"
    res = simulate(load_scenario("paper").with_overrides({"sim.duration": 1.5}))
    np.testing.assert_array_equal(load_result(tmp_path / "a").x, res.x)  # the command simulates the scenario
    cmp = subprocess.run([PY, "-m", "dualarm_ros.analyze", str(tmp_path / "a"), str(tmp_path / "b"),
                          "-o", str(tmp_path / "cmp")], capture_output=True, text=True, timeout=300)
    assert cmp.returncode == 0, cmp.stderr
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert list(data["runs"]) == ["a (paper; sim.duration=1.5; offline)",
                                  "b (paper; controller.K_I=2.0, sim.duration=1.5; offline)"]
    assert data["kinds"] == ["offline", "offline"]
    a, b = data["runs"].values()
    assert a["ticks"] == b["ticks"] == 1500
    assert a["internal_force_error_rms_N"] != b["internal_force_error_rms_N"]
    assert (tmp_path / "cmp" / "fig5_internal_force_error_arm1.png").exists()


def test_bad_overrides_are_one_line_each_and_exit_2(tmp_path):
    out = _sim("--set", "controller.K_J=1", "--set", "sim.dt=-1", "-o", str(tmp_path / "x"))
    assert out.returncode == 2
    assert out.stderr.splitlines() == ["run: controller.K_J is not a parameter; did you mean controller.K_I, "
                                       "controller.k_d?", "run: sim.dt = -1 is out of range: allowed [1e-06, 0.1] s"]
    assert not (tmp_path / "x").exists()


def test_analyze_names_what_it_cannot_read(tmp_path):
    out = subprocess.run([PY, "-m", "dualarm_ros.analyze", str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2
    assert "neither a bag" in out.stderr and "python -m dualarm_sim.run" in out.stderr
