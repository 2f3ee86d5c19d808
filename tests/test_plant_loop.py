"""simulate on the plant interface (dualarm_sim.simulation.plant_loop): the analytic engine to the bit, MuJoCo by name."""

import numpy as np
import pytest

from dualarm_sim import load_scenario
from dualarm_sim.control.controllers import make_controller
from dualarm_sim.model.plant import AnalyticPlant
from dualarm_sim.simulation.plant_loop import simulate_plant
from dualarm_sim.simulation.simulator import simulate


@pytest.mark.parametrize("name, overrides", [
    ("paper", {}),
    ("three_arms", {"sim.noise_position": 1e-5, "sim.noise_wrench": 0.01, "sim.state_delay_steps": 2}),
])
def test_the_loop_on_the_analytic_plant_is_simulates_loop_to_the_bit(name, overrides):
    sc = load_scenario(name).with_overrides(overrides)
    ref = simulate(sc, controller=make_controller(sc), duration=1.5)  # the generic loop, in Python
    got = simulate_plant(sc, AnalyticPlant(sc), controller=make_controller(sc), duration=1.5)
    for f in ("t", "x", "xd", "x_d", "q", "qd", "tau", "F_e", "F_I", "s", "F_hat", "theta"):
        assert np.array_equal(getattr(got, f), getattr(ref, f)), f
    assert got.plant_figures["engine"] == "analytic" and got.plant_figures["constraint_violation_max_m"] == 0.0


def test_simulate_runs_the_engine_plant_engine_names():
    pytest.importorskip("mujoco")
    sc = load_scenario("paper").with_overrides({"plant.engine": "mujoco"})
    res = simulate(sc, duration=0.5)
    fig = res.plant_figures
    assert fig["engine"] == "mujoco" and not res.diverged
    assert 0.0 < fig["constraint_violation_max_m"] < 1e-4  # soft grasps give, a little (measured 1.0e-5 m)
    rigid = simulate(load_scenario("paper"), duration=0.5)
    assert rigid.plant_figures is None
    assert np.abs(res.x - rigid.x).max() < 1e-4  # the same cell, the same controller (measured 1.3e-5 m)
    assert np.abs(res.x - rigid.x).max() > 0.0
