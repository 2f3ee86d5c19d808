"""The compiled closed loop (dualarm_sim.simulation.closed_loop) against its own Python form and against
the generic Python loop of simulate() that calls FuzzySlidingModeController.update.

Both paths run the same source (control_law.fsmc_step and the plant's kernels); where
they run the same operations in the same order the results agree to the last bit, so the
tolerance of 1e-12 here is far looser than what they show (see docs/performance.md)."""

import numpy as np
import pytest

from dualarm_sim import jit
from dualarm_sim.simulation import closed_loop
from dualarm_sim.control.controllers import FuzzySlidingModeController, make_controller
from dualarm_sim.errors import SimulationDiverged
from dualarm_sim.simulation.simulator import simulate

FIELDS = ("t", "x", "xd", "x_d", "xd_d", "q", "qd", "tau", "F_e", "F_I", "F_Id", "s", "F_hat", "theta")
TOL = 1e-12
LITERAL = {"controller.internal_force": "paper", "controller.K_I": 5.0, "controller.switching": "sign",
           "controller.fuzzy_input": "position", "controller.adapt_gate": 0.0, "controller.load_observer": 0.0}
NOISY = {"sim.noise_position": 1e-5, "sim.noise_velocity": 1e-4, "sim.noise_wrench": 0.05,
         "sim.state_delay_steps": 2, "sim.wrench_delay_steps": 3, "sim.seed": 7}


def short(sc, seconds=0.4, **ov):
    return sc.with_overrides({"sim.duration": seconds, **ov})


def assert_same(a, b, tol=TOL):
    for f in FIELDS:
        va, vb = getattr(a, f), getattr(b, f)
        assert va.shape == vb.shape, f
        assert np.allclose(va, vb, rtol=0.0, atol=tol), (f, np.max(np.abs(va - vb)))


def run_both(sc):
    """(fast path, generic loop) results, or their SimulationDiverged."""
    out = []
    for run in (lambda: simulate(sc), lambda: simulate(sc, controller=make_controller(sc))):
        try:
            out.append(run())
        except SimulationDiverged as err:
            out.append(err)
    return out


@pytest.mark.skipif(not jit.ENABLED, reason=f"the kernel is its Python form already: {jit.REASON}")
def test_compiled_kernel_and_its_python_form_agree(paper):
    sc = short(paper, 0.3, **NOISY)
    fast, py = closed_loop.run(sc, compiled=True), closed_loop.run(sc, compiled=False)
    assert len(fast.t) == 300 and not fast.diverged
    assert_same(fast, py)


def test_simulate_takes_the_compiled_loop_only_for_the_scenarios_own_controller(paper, monkeypatch):
    calls = []
    real = closed_loop.run
    monkeypatch.setattr(closed_loop, "run", lambda sc, duration=None: calls.append(sc) or real(sc, duration))
    sc = short(paper, 0.05)
    simulate(sc)
    simulate(sc, controller=FuzzySlidingModeController.from_scenario(sc))
    simulate(sc.replace(method="baseline"))
    assert len(calls) == (1 if jit.ENABLED else 0)


def test_which_loop_runs_is_an_argument_not_the_environment(paper, monkeypatch):
    """simulate(compiled=False) runs the Python loop, with the same numbers; DUALARM_JIT, the
    environment switch that used to choose it, no longer changes anything."""
    import importlib.util
    import os
    import subprocess
    import sys

    calls = []
    real = closed_loop.run
    monkeypatch.setattr(closed_loop, "run", lambda sc, duration=None: calls.append(sc) or real(sc, duration))
    sc = short(paper, 0.2, **NOISY)
    python, default = simulate(sc, compiled=False), simulate(sc)
    assert len(calls) == (1 if jit.ENABLED else 0)
    assert_same(python, default)
    code = "from dualarm_sim import jit; print(jit.ENABLED)"
    env = {**os.environ, "DUALARM_JIT": "0"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert out.stdout.strip() == str(importlib.util.find_spec("numba") is not None), out.stderr[-500:]


@pytest.mark.parametrize("ov", [{}, NOISY, {"controller.internal_force": "instantaneous"},
                                {"controller.internal_force": "paper", "controller.K_I": 0.5},
                                {"controller.switching": "saturation", "controller.fuzzy_input": "velocity"},
                                {"reference.kind": "circle", "reference.radius": 0.2},
                                {"reference.kind": "waypoints", "reference.segment_time": 0.2,
                                 "initial.x": [0.9, 0.85]}],
                         ids=["paper", "noisy_delayed", "instantaneous", "paper_law", "saturation_velocity",
                              "circle", "waypoints"])
def test_fast_path_equals_the_generic_loop(paper, ov):
    fast, generic = run_both(short(paper, **ov))
    assert not isinstance(fast, Exception) and not isinstance(generic, Exception)
    assert len(fast.t) == 400
    assert_same(fast, generic)


def test_noise_and_delays_reach_the_fast_path(paper):
    """The noisy, delayed run differs from the clean one, and its noise is reproducible."""
    clean, noisy = simulate(short(paper)), simulate(short(paper, **NOISY))
    assert np.max(np.abs(clean.tau - noisy.tau)) > 1e-3
    assert_same(noisy, simulate(short(paper, **NOISY)), tol=0.0)


def test_torque_limit_saturates_on_both_paths(paper):
    limit = 15.0
    fast, generic = run_both(short(paper, **{"controller.torque_limit": limit}))
    assert np.isclose(np.max(np.abs(fast.tau)), limit, rtol=0.0, atol=1e-12)  # the limit was hit
    assert_same(fast, generic)


def test_paper_literal_diverges_at_the_same_tick_with_the_same_cause(paper):
    fast, generic = run_both(short(paper, 1.0, **LITERAL))
    assert isinstance(fast, SimulationDiverged) and isinstance(generic, SimulationDiverged)
    assert "internal-force error" in fast.cause
    assert (fast.time, fast.cause, str(fast)) == (generic.time, generic.cause, str(generic))
    a, b = fast.result, generic.result
    assert a.diverged and (a.diverged_at, a.cause) == (b.diverged_at, b.cause)
    assert 0 < len(a.t) < 100
    assert_same(a, b)
