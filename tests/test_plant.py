"""The plant interface (dualarm_sim.model.plant) and its schema section, with or without MuJoCo."""

import subprocess
import sys

import pytest

from dualarm_sim import ParameterError, load_scenario
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.model.engines import make_plant
from dualarm_sim.model.plant import MUJOCO_MISSING, AnalyticPlant
from dualarm_sim.params.plant import PlantParams


def test_the_analytic_plant_steps_as_the_model_does():
    sc = load_scenario("paper")
    plant, model = AnalyticPlant(sc), MultiArmSystem.from_scenario(sc)
    x, xd = sc.initial.x, sc.initial.xdot
    for tau in ([(3.0, -1.0), (-2.0, 0.5)], [(0.0, 0.0), (1.0, 1.0)]):
        F = plant.step(tau, sc.sim.dt)
        x, xd, F_ref, qs, qds = model.advance(x, xd, tau, sc.sim.dt / sc.sim.substeps, sc.sim.substeps)
        m = plant.measure()
        assert (m.x, m.xd, m.q, m.qd, F, m.F_e) == (x, xd, qs, qds, F_ref, F_ref)  # to the bit
    assert m.t == pytest.approx(2 * sc.sim.dt)


def test_choosing_mujoco_without_it_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails
    sc = load_scenario("paper").with_overrides({"plant.engine": "mujoco"})
    with pytest.raises(ParameterError) as err:
        make_plant(sc)
    assert str(err.value) == MUJOCO_MISSING and "\n" not in MUJOCO_MISSING
    assert "pip install 'dualarm[mujoco]'" in MUJOCO_MISSING


#: A Python that cannot import mujoco (installed or not), then runs a module as ``python -m``.
HIDDEN = ("import runpy, sys; sys.modules['mujoco'] = None; module = sys.argv.pop(1); "
          "runpy.run_module(module, run_name='__main__', alter_sys=True)")


@pytest.mark.parametrize("module", ["dualarm_sim.run", "dualarm_ros.run_all"])
def test_without_mujoco_a_command_says_which_extra_to_install(module, tmp_path):
    """A command asked for MuJoCo where it cannot be imported: one line naming the extra,
    exit 2, nothing started (run_all checks before any child)."""
    r = subprocess.run([sys.executable, "-c", HIDDEN, module, "--set", "plant.engine=mujoco", "--duration",
                        "0.1", "-o", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.strip().splitlines() == [f"{module.split('.')[1]}: {MUJOCO_MISSING}"]
    assert not any(tmp_path.iterdir())  # no run written


@pytest.mark.parametrize("name, value, match", [
    ("plant.engine", "bullet", "one of 'analytic', 'mujoco'"),
    ("plant.timestep", 0.0, r"out of range: allowed \[1e-06, 0.01\] s"),
    ("plant.integrator", "rk4", "one of 'Euler', 'RK4', 'implicit', 'implicitfast'"),
    ("plant.solref_timeconst", -0.01, r"allowed \(0, 1\] s"),
    ("plant.solimp", [0.9, 0.95, 0.001, 0.5], "has length 4: allowed length 5"),
    ("plant.solimp", [1.0, 0.95, 0.001, 0.5, 2.0], r"plant.solimp\[0\] = 1.0 is out of range"),
    ("plant.solimp", [0.9, 0.95, 0.0, 0.5, 2.0], r"plant.solimp\[2\] = 0.0 is out of range: allowed \(0, 1\]"),
    ("plant.solimp", [0.9, 0.95, 0.001, 0.5, 20.0], r"plant.solimp\[4\] = 20.0 is out of range: allowed \[1, 10\] \(power\)"),
])
def test_the_plant_section_is_validated(name, value, match):
    with pytest.raises(ParameterError, match=match):
        load_scenario("paper").with_overrides({name: value})


def test_the_timestep_must_divide_the_period():
    assert PlantParams(timestep=0.0002).substeps(0.001) == 5
    with pytest.raises(ParameterError, match="does not divide sim.dt"):
        PlantParams(timestep=0.0003).substeps(0.001)
