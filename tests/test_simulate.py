"""Simulation options, metrics and the reproduction command."""

import json
import math

import numpy as np
import pytest

from dualarm_sim.analysis import metrics
from dualarm_sim.errors import SimulationDiverged
from dualarm_sim.reference.trajectory import Reference
from dualarm_sim.simulation.simulator import simulate


def test_result_arrays_have_documented_shapes(paper):
    res = simulate(paper.with_overrides({"sim.duration": 0.05}))
    n = 50
    assert res.t.shape == (n,) and res.x.shape == (n, 2) and res.q.shape == (n, 2, 2)
    assert res.tau.shape == (n, 2, 2) and res.F_e.shape == (n, 2, 2) and res.F_I.shape == (n, 4)
    assert res.s.shape == (n, 2) and res.theta.shape == (n, 2, 5)
    assert np.allclose(res.t[1] - res.t[0], 1e-3)


def test_noise_and_delay_options_change_the_run_reproducibly(paper):
    base = paper.with_overrides({"sim.duration": 0.5})
    clean = simulate(base)
    noisy = base.with_overrides({"sim.noise_position": 1e-5, "sim.noise_velocity": 1e-4,
                                 "sim.noise_wrench": 0.01, "sim.seed": 3})
    a, b = simulate(noisy), simulate(noisy)
    assert np.array_equal(a.x, b.x)                       # seeded
    assert not np.array_equal(a.x, clean.x)
    delayed = simulate(base.with_overrides({"sim.state_delay_steps": 2, "sim.wrench_delay_steps": 3}))
    assert not np.array_equal(delayed.x, clean.x) and np.isfinite(delayed.x).all()


class Limp:
    """A controller that applies no torque: the object falls."""

    def reset(self):
        pass

    def update(self, t, dt, meas, ref):
        return [(0.0, 0.0)] * len(meas.q)


def test_divergence_stops_with_time_and_cause(paper):
    sc = paper.with_overrides({"sim.duration": 2.0, "initial.x": [0.8, 0.8]})
    with pytest.raises(SimulationDiverged, match=r"tracking error \|x - x_d\| = 1\.\d+ m exceeds") as info:
        simulate(sc, controller=Limp())
    err = info.value
    assert 0.3 < err.time < 1.0 and err.result.t.size > 0
    assert np.isfinite(err.result.x).all()
    # with a lax error bound, the fall ends at the workspace boundary instead
    lax = sc.with_overrides({"sim.divergence_error": 100.0})
    with pytest.raises(SimulationDiverged, match=r"arm \d .* point .* reach"):
        simulate(lax, controller=Limp())


def test_references_are_consistent_derivatives(paper):
    for kind in ("cosine", "circle", "waypoints"):
        ref = Reference(paper.reference.replace(kind=kind))
        h = 1e-5
        for t in (0.3, 1.7, 2.5, 3.9):
            x0, v0, a0 = ref.state(t)
            xp, vp, _ = ref.state(t + h)
            xm, vm, _ = ref.state(t - h)
            assert np.allclose((np.array(xp) - xm) / (2 * h), v0, atol=1e-6)
            assert np.allclose((np.array(vp) - vm) / (2 * h), a0, atol=1e-5)
    wp = Reference(paper.reference.replace(kind="waypoints"))
    assert wp.state(0.0)[0] == (0.8, 0.8) and wp.state(10.0)[0] == (0.7, 1.0)


def test_internal_force_step(paper):
    ref = Reference(paper.reference.replace(F_Id_step_time=2.0, F_Id_step=(8.0, 0.0, -8.0, 0.0)))
    assert ref.internal_force(1.0) == (5.0, 5.0, -5.0, -5.0)
    assert ref.internal_force(2.5) == (8.0, 0.0, -8.0, 0.0)


def test_metrics_known_answers():
    t = np.arange(0.0, 30.0, 0.001)
    e = np.zeros((t.size, 2))
    e[t < 0.7, 0] = 0.01                      # exceeds 6 mm until 0.699 s
    e[:, 1] = 2e-4 * np.sign(np.sin(t))
    assert metrics.settling_time(t, e)[0] == pytest.approx(0.699)
    assert metrics.settling_time(t, e)[1] == 0.0
    assert metrics.mse_at_instants(t, e)[1] == pytest.approx(4e-8)
    tau = np.zeros((4, 1, 2))
    tau[1:, 0, 0] = [1.0, -1.0, 1.0]
    assert metrics.chattering(tau) == pytest.approx((1 + 2 + 2) / 6)
    assert metrics.internal_force_error(t, np.ones((t.size, 4)) * 0.5) == (0.5, 0.5)


def test_reproduce_writes_summary_and_figures(tmp_path):
    from dualarm_sim.experiments import reproduce

    assert reproduce.main(["-o", str(tmp_path), "--duration", "1.5", "--jobs", "1"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    sc = summary["scenarios"]
    assert set(sc) == {"paper_literal", "paper_minimal", "proposed", "proposed_mujoco", "baseline"}
    for name, m in sc.items():
        if "unavailable" in m:  # MuJoCo not installed
            continue
        for key in ("mse", "settling_time_s", "internal_force_error_rms_N", "internal_force_error_max_N",
                    "diverged", "diverged_at_s", "wall_time_s"):
            assert key in m, (name, key)
    assert sc["paper_literal"]["diverged"] is True and sc["paper_literal"]["diverged_at_s"] < 0.05
    assert sc["proposed"]["diverged"] is False and sc["proposed"]["internal_force_error_rms_N"] < 0.1
    assert summary["paper_claims"]["proposed"]["mse"] == [0.58e-7, 0.05e-7]
    assert summary["internal_force_gain_study"]["0.5"]["diverged"] is False
    assert summary["internal_force_gain_study"]["5"]["diverged"] is True
    for f in ("fig3_position_tracking.png", "fig4_tracking_error.png",
              "fig5_internal_force_error_arm1.png", "fig6_internal_force_error_arm2.png"):
        assert (tmp_path / f).stat().st_size > 10_000
    assert "| MSE x1, x2" in (tmp_path / "summary.md").read_text()
    assert not math.isnan(sc["proposed"]["mse"][0])


def test_a_runs_wall_time_leaves_the_compilation_out(monkeypatch):
    """numba's compilation (or cache load) happens before the timed run: a 0.5 s delay
    added to it does not show in the run's wall time."""
    import time as _time

    from dualarm_sim import jit
    from dualarm_sim.params.scenario import load_scenario
    from dualarm_sim.simulation.simulator import simulate

    if not jit.ENABLED:
        pytest.skip(jit.REASON)
    calls = []
    real = jit.ready

    def slow_ready(*args):
        calls.append(1)
        _time.sleep(0.5)
        return real(*args)

    monkeypatch.setattr(jit, "ready", slow_ready)
    res = simulate(load_scenario("paper").with_overrides({"sim.duration": 0.01}))
    assert calls and res.wall_time < 0.4, (len(calls), res.wall_time)
