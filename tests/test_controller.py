"""The controller (eqs. 15-25), its internal-force designs and the comparison method."""

import math

import numpy as np
import pytest

from dualarm_sim.control.controllers import (AdaptivePositionController, FuzzySlidingModeController,
                                    Measurement, ReferenceSample, controller_params, make_controller)
from dualarm_sim.errors import SimulationDiverged
from dualarm_sim.control.fuzzy import adapt_weights, fuzzy_basis
from dualarm_sim.analysis.metrics import internal_force_error, mse_at_instants
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.simulation.simulator import simulate

CENTERS = (-math.pi / 6, -math.pi / 12, 0.0, math.pi / 12, math.pi / 6)


def test_fuzzy_basis_is_normalised_and_finite_far_outside():
    for u in (-1e3, -0.3, 0.0, 0.1, 0.8, 1.1, 50.0):
        z = fuzzy_basis(u, CENTERS, math.pi / 24)
        assert all(math.isfinite(v) and v >= 0 for v in z)
        assert sum(z) == pytest.approx(1.0, abs=1e-12)
    # at a centre, that set dominates; beyond PB, PB takes everything
    assert np.argmax(fuzzy_basis(math.pi / 12, CENTERS, math.pi / 24)) == 3
    assert fuzzy_basis(1.1, CENTERS, math.pi / 24)[4] == pytest.approx(1.0)


def test_adaptive_law_sign_and_rate():
    theta = [0.1] * 5
    zeta = [0.0, 0.0, 1.0, 0.0, 0.0]
    adapt_weights(theta, zeta, s_j=0.5, gamma=0.01, dt=0.001)  # dTheta = -Gamma^-1 s zeta
    assert theta[2] == pytest.approx(0.1 - 0.001 * 0.5 / 0.01)
    assert theta[0] == 0.1


def _meas_and_ref(sc, x=(0.9, 0.85), xd=(0.05, -0.02)):
    m = MultiArmSystem.from_scenario(sc)
    qs, qds = m.joint_state(x, xd)
    _, F_e = m.accel_and_forces(x, xd, [(0.0, 0.0)] * m.k)
    meas = Measurement(0.0, x, xd, qs, qds, F_e)
    ref = ReferenceSample((0.9, 0.85), (0.05, -0.02), (0.0, 0.0), sc.reference.F_Id)
    return m, meas, ref


def test_on_reference_the_law_is_model_based_computed_torque(paper):
    """With zero error and no fuzzy/robust terms, (17) and (25) give exactly the torque that
    produces xddot_d and F_I = F_Id on the true plant (feed-forward mode, exact model)."""
    sc = paper.with_overrides({"controller.fuzzy": False, "controller.w": 0.0,
                               "friction.viscous": 0.0, "friction.coulomb": 0.0})
    m, meas, ref = _meas_and_ref(sc)
    ctrl = FuzzySlidingModeController.from_scenario(sc)
    tau = ctrl.update(0.0, 0.001, meas, ref)
    xdd, F_e = m.accel_and_forces(meas.x, meas.xd, tau)
    assert np.allclose(xdd, ref.xdd, atol=1e-9)
    assert np.allclose(m.internal_force(F_e), ref.F_Id, atol=1e-9)


def test_state_reset_restores_weights(paper):
    ctrl = FuzzySlidingModeController.from_scenario(paper)
    _, meas, ref = _meas_and_ref(paper, x=(0.91, 0.85))  # |s| = 0.15 m/s, inside the gate
    ref = ReferenceSample((0.9, 0.85), (0.0, 0.0), (0.0, 0.0), paper.reference.F_Id)
    for _ in range(5):
        ctrl.update(0.0, 0.001, meas, ref)
    assert ctrl.state.theta[0] != [0.1] * 5
    ctrl.reset()
    assert ctrl.state.theta == [[0.1] * 5, [0.1] * 5]
    assert ctrl.state.ticks == 0


@pytest.mark.parametrize("method, gain", [("fuzzy_smc", "controller.k_d"), ("baseline", "baseline.k_d")])
def test_every_controller_takes_new_gains_and_keeps_its_memory(paper, method, gain):
    """One interface for every controller: ``set_params(controller_params(sc))`` between two
    updates keeps the memory (weights, mass estimate, tick count) and the next torque is
    that of the new gain."""
    import copy

    sc = paper.replace(method=method)
    changed = sc.with_overrides({gain: 2 * controller_params(sc).k_d})
    _, meas, ref = _meas_and_ref(sc, x=(0.91, 0.85))
    live, unchanged = make_controller(sc), make_controller(sc)
    for ctrl in (live, unchanged):
        ctrl.reset()
        ctrl.update(0.0, 0.001, meas, ref)
    memory = copy.deepcopy(vars(live.state))
    live.set_params(controller_params(changed))
    assert live.params == controller_params(changed) != controller_params(sc)
    assert vars(live.state) == memory and live.state.ticks == 1
    assert live.update(0.001, 0.001, meas, ref) != unchanged.update(0.001, 0.001, meas, ref)


def short(sc, seconds=3.0, **ov):
    return sc.with_overrides({"sim.duration": seconds, **ov})


def test_paper_literal_internal_force_law_diverges_and_is_reported(paper):
    sc = short(paper, 1.0, **{"controller.internal_force": "paper", "controller.K_I": 5.0})
    with pytest.raises(SimulationDiverged, match="internal-force error") as info:
        simulate(sc)
    assert info.value.time < 0.02                       # within milliseconds
    assert info.value.result is not None and info.value.result.diverged


@pytest.mark.parametrize("K_I, stable", [(0.5, True), (0.9, True), (1.2, False), (2.0, False)])
def test_stable_range_of_K_I_with_one_period_old_wrench(paper, K_I, stable):
    sc = short(paper, 2.0, **{"controller.internal_force": "paper", "controller.K_I": K_I})
    if stable:
        res = simulate(sc)
        assert np.isfinite(res.F_I).all() and not res.diverged
    else:
        with pytest.raises(SimulationDiverged, match="internal-force error"):
            simulate(sc)


def test_feedforward_keeps_published_K_I_stable_and_accurate(paper):
    res = simulate(short(paper, 3.0))
    assert paper.controller.K_I == 5.0
    rms, mx = internal_force_error(res.t, res.e_FI)
    assert rms <= 0.1
    # and far better than what the stable paper-law gain achieves
    lit = simulate(short(paper, 3.0, **{"controller.internal_force": "paper", "controller.K_I": 0.5}))
    assert internal_force_error(lit.t, lit.e_FI)[0] > 10 * rms


def test_instantaneous_mode_gives_theoretical_error_fraction(paper):
    """Solving the algebraic loop: e = F_Im / (1 + K_I); with K_I = 0 the error is F_Im itself."""
    r5 = simulate(short(paper, 2.0, **{"controller.internal_force": "instantaneous"}))
    r0 = simulate(short(paper, 2.0, **{"controller.internal_force": "instantaneous", "controller.K_I": 0.0}))
    ratio = internal_force_error(r0.t, r0.e_FI)[0] / internal_force_error(r5.t, r5.e_FI)[0]
    assert ratio == pytest.approx(6.0, rel=0.05)


def test_proposed_tracks_better_than_baseline(paper):
    prop = simulate(short(paper, 8.0))
    base = simulate(short(paper, 8.0).replace(method="baseline"))
    mp = mse_at_instants(prop.t, prop.e)
    mb = mse_at_instants(base.t, base.e)
    assert max(mp) < 1e-9
    assert all(p < b for p, b in zip(mp, mb))


def test_baseline_adapts_object_mass(paper):
    sc = short(paper, 10.0, **{"object.mass": 3.0, "controller.model_object_mass": 2.0,
                               "friction.viscous": 0.0, "friction.coulomb": 0.0})
    ctrl = AdaptivePositionController.from_scenario(sc.replace(method="baseline"))
    assert ctrl.state.mass_hat == 2.0
    simulate(sc, controller=ctrl)
    assert abs(ctrl.state.mass_hat - 3.0) < abs(2.0 - 3.0) / 2


ROBUST = {"object.mass": 3.0, "controller.model_object_mass": 2.0, "friction.viscous": 0.5,
          "friction.coulomb": 0.5}


def test_load_observer_measures_the_unmodelled_load(paper):
    """From the wrench and the arm model alone, the observer recovers the load the model
    leaves out: (m - m_model)(xddot + g e_y) + friction, to round-off (beta = 1)."""
    sc = paper.with_overrides({**ROBUST, "controller.load_observer": 1.0})
    plant, meas0, ref = _meas_and_ref(sc)
    ctrl = FuzzySlidingModeController.from_scenario(sc)
    tau = ctrl.update(0.0, 0.001, meas0, ref)
    assert ctrl.state.load_hat == [0.0, 0.0]            # no wrench of a known torque yet
    xdd, F_e = plant.accel_and_forces(meas0.x, meas0.xd, tau)
    meas1 = Measurement(0.001, meas0.x, meas0.xd, meas0.q, meas0.qd, F_e)
    ctrl.update(0.001, 0.001, meas1, ref)
    f = plant.object_friction(meas0.xd)
    g = sc.object.gravity
    expected = [1.0 * xdd[0] + f[0], 1.0 * (xdd[1] + g) + f[1]]
    assert abs(expected[1]) > 5.0                        # mostly the 1 kg of unmodelled weight
    assert np.allclose(ctrl.state.load_hat, expected, rtol=0.0, atol=1e-9)


def test_load_observer_meets_the_paper_claim_on_the_harder_plant(paper):
    """3 kg object, 2 kg model, 5x friction: with the observer the MSE at t = 1 and 4 s stays
    below the paper's nominal claim (5e-9 for x2); without it, it does not."""
    on = simulate(short(paper, 4.5, **ROBUST))
    off = simulate(short(paper, 4.5, **ROBUST, **{"controller.load_observer": 0.0}))
    assert paper.controller.load_observer > 0.0
    assert max(mse_at_instants(on.t, on.e)) < 5e-9
    assert mse_at_instants(off.t, off.e)[1] > 5e-9


def test_torque_limit_is_respected(paper):
    res = simulate(short(paper, 1.0, **{"controller.torque_limit": 30.0}))
    assert np.abs(res.tau).max() <= 30.0 + 1e-12


def test_grasp_constraint_holds_at_every_step(any_k):
    res = simulate(short(any_k, 1.0))
    m = MultiArmSystem.from_scenario(any_k)
    worst = 0.0
    for x, q in zip(res.x, res.q):
        for arm, qi in zip(m.arms, q):
            p = arm.fk(*qi)
            worst = max(worst, abs(p[0] - x[0] - arm.rx), abs(p[1] - x[1] - arm.ry))
    assert worst < 1e-12
    assert np.abs(res.F_I.reshape(len(res.t), -1, 2).sum(axis=1)).max() < 1e-9
