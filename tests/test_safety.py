"""dualarm_sim.control.safety.SafeHoldSupervisor: the plant's watchdog, offline.

The scenario's graph section: watchdog_timeout 10 ms (N = 10 periods of 1 ms),
hold_damping 50 N*m*s/rad, hold_ramp 50 ms.
"""

import tracemalloc

import numpy as np
import pytest

from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.control.safety import ENGAGED, RESUMED, SafeHoldSupervisor, safe_hold_torques

TAU = [(1.0, 2.0), (3.0, 4.0)]   # a command no hold could give
X, XD = (0.9, 1.0), (0.2, -0.1)  # moving, so the damping shows in the torque


@pytest.fixture
def model(paper):
    return MultiArmSystem.from_scenario(paper)


@pytest.fixture
def sup(model, paper):
    return SafeHoldSupervisor.from_scenario(model, paper)


def hold(model, damping, x=X, xd=XD):
    qs, qds = model.joint_state(x, xd)
    return safe_hold_torques(model, qs, qds, damping)


def test_command_is_held_for_the_timeout_then_the_hold_engages_once(sup, model):
    assert sup.timeout_steps == 10
    for k in range(100, 111):  # k - 100 <= 10: the command of tick 100 still holds
        assert sup.select(k, (100, TAU), X, XD) is TAU
        assert sup.event is None and not sup.state.holding
    tau = sup.select(111, (100, TAU), X, XD)
    assert sup.event == ENGAGED and sup.state.holding and sup.state.engagements == 1
    np.testing.assert_allclose(tau, hold(model, 0.1 * 50.0))  # the ramp starts at 10 %
    assert sup.state.hold_started_s == pytest.approx(0.111)
    assert sup.state.last_command_s == pytest.approx(0.100)
    assert sup.state.hold_from == X
    assert sup.message() == ("no valid command for 10 periods at t = 0.111 s: "
                             "safe hold (gravity compensation + damping)")
    for k in range(112, 120):  # still holding: no second event
        sup.select(k, (100, TAU), X, XD)
        assert sup.event is None
    assert sup.state.engagements == 1 and sup.state.hold_steps == 9
    assert list(sup.state.hold_ticks) == list(range(111, 120))


def test_hold_damping_ramps_from_10_percent_to_full_over_hold_ramp(sup, model):
    sup.select(0, (0, TAU), X, XD)
    k0 = 11
    damping = {}
    for k in range(k0, k0 + 80):
        damping[k] = sup.select(k, (0, TAU), X, XD)
    np.testing.assert_allclose(damping[k0], hold(model, 5.0))
    np.testing.assert_allclose(damping[k0 + 25], hold(model, 50.0 * (0.1 + 0.9 * 0.5)))  # halfway
    np.testing.assert_allclose(damping[k0 + 50], hold(model, 50.0))
    np.testing.assert_allclose(damping[k0 + 79], hold(model, 50.0))  # full, not beyond
    # the damping term is what changes: with xd = 0 every stage gives the same torque
    assert not np.allclose(damping[k0], damping[k0 + 50])


def test_hold_ramp_zero_damps_in_full_at_once(model):
    sup = SafeHoldSupervisor(model, 0.001, 0.01, 50.0, 0.0)
    sup.select(0, (0, TAU), X, XD)
    np.testing.assert_allclose(sup.select(11, (0, TAU), X, XD), hold(model, 50.0))


def test_commands_returning_resume_with_the_distance_moved(sup, model):
    sup.select(0, (0, TAU), X, XD)
    sup.select(11, (0, TAU), X, XD)
    assert sup.event == ENGAGED
    x_now = (X[0] + 0.003, X[1] - 0.004)  # 5 mm from where the hold began
    assert sup.select(40, (40, TAU), x_now, XD) is TAU
    assert sup.event == RESUMED and not sup.state.holding
    assert sup.state.moved_at_resume_m == pytest.approx(0.005)
    assert sup.message() == ("commands resumed at t = 0.040 s; leaving safe hold "
                             "(the object moved 5.00 mm during it)")
    sup.select(41, (41, TAU), x_now, XD)
    assert sup.event is None and sup.message() is None
    # a second gap is a second engagement
    sup.select(52, (41, TAU), x_now, XD)
    assert sup.event == ENGAGED and sup.state.engagements == 2
    assert sup.state.hold_from == x_now and sup.state.last_command_s == pytest.approx(0.041)


def test_before_the_first_command_the_hold_is_silent_until_the_timeout(sup, model):
    for k in range(0, 11):
        tau = sup.select(k, None, X, XD)
        np.testing.assert_allclose(tau, hold(model, 50.0))  # full damping, no ramp
        assert sup.event is None and not sup.state.holding
    assert sup.state.engagements == 0 and sup.state.hold_steps == 0
    sup.select(11, None, X, XD)  # the controller never came: now it is an alarm
    assert sup.event == ENGAGED and sup.state.engagements == 1
    assert sup.state.last_command_s is None
    # the first command ends it
    assert sup.select(12, (12, TAU), X, XD) is TAU and sup.event == RESUMED


def test_the_first_command_in_time_raises_no_alarm(sup):
    for k in range(0, 5):
        sup.select(k, None, X, XD)
    for k in range(5, 200):
        assert sup.select(k, (k, TAU), X, XD) is TAU
        assert sup.event is None
    assert sup.state.engagements == 0 and sup.state.late == 0


def test_late_commands_are_counted_with_their_ticks(sup):
    sup.select(0, (0, TAU), X, XD)
    for k in range(1, 6):
        sup.select(k, (k - 1, TAU), X, XD)  # answers the previous state: late
    sup.select(6, (6, TAU), X, XD)          # on time
    sup.select(7, (4, TAU), X, XD)          # three periods late, still within the timeout
    assert sup.state.late == 6
    assert list(sup.state.late_ticks) == [1, 2, 3, 4, 5, 7]
    assert sup.state.hold_steps == 0


def test_reset_forgets_the_run(sup):
    sup.select(0, None, X, XD)
    sup.select(20, None, X, XD)
    sup.select(21, (19, TAU), X, XD)
    sup.reset()
    st = sup.state
    assert (st.holding, st.engagements, st.hold_steps, st.late, st.hold_from, st.event) == \
        (False, 0, 0, 0, None, None)
    assert not st.late_ticks and not st.hold_ticks
    sup.select(5, None, X, XD)
    assert sup.event is None  # before the timeout again: silent


def test_hold_at_rest_is_an_equilibrium_of_the_plant(sup, model, paper):
    """Gravity compensation of arms and object: at rest the object does not accelerate."""
    x = tuple(paper.initial.x)
    tau = sup.select(11, None, x, (0.0, 0.0))
    xdd, _ = model.accel_and_forces(x, (0.0, 0.0), tau)
    np.testing.assert_allclose(xdd, (0.0, 0.0), atol=1e-9)


def test_the_commanded_path_allocates_nothing(sup):
    """It runs in the plant's 1 kHz tick (dualarm_ros.runtime.idle: no work there that can
    wait). 1000 periods on a fresh command: not one object (>= 16 bytes) per period."""
    cmd = (500, TAU)
    select = sup.select

    def periods():
        for _ in range(1000):
            select(500, cmd, X, XD)

    periods()
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        start = tracemalloc.get_traced_memory()[0]
        periods()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak - start < 1000, peak - start
    assert sup.state.late == 0  # the fresh path, not the late one (whose tick log grows)
