"""dualarm_sim.simulation.inputs: the pairing of state, wrench and reference by tick, offline."""

import math

import numpy as np
import pytest

from dualarm_sim.simulation.inputs import ADDED, DUPLICATE, STALE, InputBuffer, StreamedReference
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.reference.trajectory import Reference
from dualarm_sim.simulation.simulator import simulate

REST = (0.0, 9.8)


def F(k, arm):
    """A sample that names its tick and arm."""
    return (float(k), float(arm))


def fed(n_arms=2, delay=1, upto=10, keep=64):
    """A buffer fed arm by arm with the rest sample (tick -1) and ticks 0..upto."""
    buf = InputBuffer(n_arms, delay, keep=keep)
    for arm in range(n_arms):
        buf.add_wrench(arm, -1, REST)
    for k in range(upto + 1):
        for arm in range(n_arms):
            assert buf.add_wrench(arm, k, F(k, arm)) == ADDED
    return buf


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_tick_k_pairs_with_the_wrench_of_tick_k_minus_the_delay(delay):
    buf = fed(delay=delay)
    for k in range(delay, 11 + delay):
        assert buf.wrench_for(k) == [F(k - delay, 0), F(k - delay, 1)]
    assert buf.wrench_tick(7) == 7 - delay


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_every_tick_before_the_start_pairs_with_the_rest_sample(delay):
    buf = fed(delay=delay, upto=-1)
    for k in range(delay):
        assert buf.wrench_tick(k) == -1
        assert buf.wrench_for(k) == [REST, REST]
    assert buf.wrench_for(delay) is None  # tick 0's sample is not in
    assert buf.wrench_for(delay, exact=False) == [REST, REST] and buf.stale_wrench == 1


def test_exact_waits_and_newest_older_answers_with_the_previous_row():
    buf = fed(upto=4)
    assert buf.add_wrench(0, 5, F(5, 0)) == ADDED  # arm 2's sample of tick 5 still out
    assert buf.wrench_for(6) is None
    assert not buf.wrench_in(6)
    assert buf.stale_wrench == 0
    # the wall clock must answer now: the newest complete row, never a mix of ticks
    assert buf.wrench_for(6, exact=False) == [F(4, 0), F(4, 1)]
    assert buf.stale_wrench == 1
    buf.add_wrench(1, 5, F(5, 1))
    assert buf.wrench_in(6) and buf.wrench_for(6) == [F(5, 0), F(5, 1)]
    assert buf.wrench_for(6, exact=False) == [F(5, 0), F(5, 1)] and buf.stale_wrench == 1


def test_newest_older_skips_lost_samples_within_keep():
    buf = fed(upto=3, keep=8)
    for k in (7, 8):  # ticks 4-6 lost
        for arm in (0, 1):
            buf.add_wrench(arm, k, F(k, arm))
    assert buf.wrench_for(6) is None
    assert buf.wrench_for(6, exact=False) == [F(3, 0), F(3, 1)]
    assert buf.wrench_for(9, exact=False) == [F(8, 0), F(8, 1)]  # exact there: not stale
    assert buf.stale_wrench == 1
    for k in range(9, 30):
        for arm in (0, 1):
            buf.add_wrench(arm, k, F(k, arm))
    assert buf.wrench_for(5, exact=False) is None  # tick 3 is more than keep ticks back


def test_newest_older_reaches_back_a_whole_ring():
    buf = fed(upto=3, keep=8)
    for arm in (0, 1):
        buf.add_wrench(arm, 10, F(10, arm))  # ticks 4-9 lost; tick 10 took tick 2's slot
    assert buf.wrench_for(10, exact=False) == [F(3, 0), F(3, 1)]  # 8 ticks back: still held
    assert buf.wrench_for(3, exact=False) is None


def test_duplicates_are_ignored_and_older_samples_refused():
    buf = fed(upto=5)
    assert buf.add_wrench(0, 5, (99.0, 99.0)) == DUPLICATE
    assert buf.add_wrench(1, 3, (99.0, 99.0)) == STALE
    assert buf.wrench_for(6) == [F(5, 0), F(5, 1)]
    assert buf.wrench_for(4) == [F(3, 0), F(3, 1)]


def test_states_by_tick_with_the_state_delay():
    buf = InputBuffer(2, 1, state_delay_steps=2)
    assert [buf.state_tick(k) for k in range(5)] == [0, 0, 0, 1, 2]
    assert buf.add_state(-1, "before") == STALE
    for k in range(6):
        assert buf.add_state(k, f"s{k}") == ADDED
        # before enough history: the first state (as the offline loop always did)
        assert buf.state_for(k) == (max(k - 2, 0), f"s{max(k - 2, 0)}")
    assert buf.add_state(5, "again") == DUPLICATE and buf.add_state(4, "old") == STALE
    assert buf.newest_state == (5, "s5")
    assert buf.state_for(9) is None  # tick 7 not in


def test_ready_needs_the_state_and_the_wrench_that_pairs_with_it():
    buf = fed(upto=4)
    assert not buf.ready(0)  # no state
    buf.add_state(5, "s5")
    assert buf.ready(5) and buf.ready(3) and not buf.ready(6)
    buf.add_state(6, "s6")
    assert not buf.ready(6)  # wrench of tick 5 missing
    buf.add_wrench(0, 5, F(5, 0))
    assert not buf.ready(6)
    buf.add_wrench(1, 5, F(5, 1))
    assert buf.ready(6)


def test_rows_given_at_once_are_returned_as_given_and_reset_forgets():
    buf = InputBuffer(2, 1, keep=1)
    assert buf.keep == 2  # the delay plus one: all an exact lookup needs
    rows = [[F(k, 0), F(k, 1)] for k in range(-1, 10)]
    for k, row in zip(range(-1, 10), rows):
        if k >= 0:
            assert buf.wrench_for(k) is rows[k]  # the row of tick k - 1
        buf.add_wrenches(k, row)
    buf.reset()
    assert buf.wrench_for(3) is None and buf.newest_wrench is None and buf.newest_state is None


def test_bad_delays_are_refused():
    with pytest.raises(ValueError, match=r"wrench_delay_steps = 0 \(allowed >= 1\)"):
        InputBuffer(2, 0)
    with pytest.raises(ValueError, match=r"state_delay_steps = -1 \(allowed >= 0\)"):
        InputBuffer(2, 1, -1)


# ------------------------------------------------------------------ reference
def streamed(paper, first, last, dt=0.001):
    """The windows the reference node would send, ticks first..last, from Reference."""
    ref = Reference(paper.reference)
    s = StreamedReference(dt)
    s.add_trajectory(first, [ref.state(j * dt) for j in range(first, last + 1)])
    s.add_internal_force([(first, ref.internal_force(first * dt))], now_tick=first)
    return ref, s


def test_streamed_reference_on_the_grid_is_the_reference_unchanged(paper):
    ref, s = streamed(paper, 100, 300)
    for k in (100, 157, 300):
        a, b = ref.sample(k * 0.001), s.sample(k * 0.001)
        assert (a.x, a.xd, a.xdd, a.F_Id) == (b.x, b.xd, b.xdd, b.F_Id)  # bit for bit
    # between knots: the quintic Hermite interpolant, close to the cosine
    a, b = ref.sample(0.1575), s.sample(0.1575)
    np.testing.assert_allclose(b.x, a.x, atol=1e-12)
    assert s.covers(0.2) and not s.covers(0.0995) and not s.covers(0.3005)
    assert s.covered_until == pytest.approx(0.3)
    with pytest.raises(LookupError, match="does not cover"):
        s.sample(0.35)


def test_streamed_internal_force_is_piecewise_constant_and_newer_windows_replace(paper):
    s = StreamedReference(0.001, keep=0.5)
    s.add_trajectory(0, [((0.8, 0.8), (0.0, 0.0), (0.0, 0.0))] * 3000)
    a, b = (5.0, 5.0, -5.0, -5.0), (8.0, 0.0, -8.0, 0.0)
    assert s.internal_force(0.0) is None and not s.covers(0.0)
    s.add_internal_force([(0, a), (100, a), (200, a)], now_tick=0)
    assert s.force == [(0, a)]  # equal points add nothing
    s.add_internal_force([(150, a), (2000, b)], now_tick=100)
    assert s.internal_force(1.999) == a and s.internal_force(2.0) == b
    assert s.sample(2.0).F_Id == b
    s.add_internal_force([(2001, a)], now_tick=100)
    assert s.internal_force(2001 * 0.001) == a  # 2001 * 0.001 / 0.001 < 2001 in floats
    s.add_internal_force([(2000, b)], now_tick=100)
    s.add_internal_force([(1500, a)], now_tick=1000)  # a newer window replaces what it covers
    assert s.force == [(0, a)] and s.internal_force(2.5) == a
    s.add_internal_force([(2100, b)], now_tick=2700)  # points superseded 0.5 s ago go
    assert s.force == [(2100, b)]


# ------------------------------------------------------------------ offline use
def test_simulate_pairs_tick_k_with_the_wrench_recorded_at_k_minus_the_delay(paper):
    """What the controller saw is the plant's recorded F_e of tick k - d (F_e0 before 0)."""

    class Spy:
        def __init__(self):
            self.seen = []

        def reset(self):
            pass

        def update(self, t, dt, meas, ref):
            self.seen.append((meas.t, [tuple(f) for f in meas.F_e], ref.x))
            return [(0.0, 0.0)] * len(meas.q)  # limp: the object falls, the wrench changes

    for d_F, d_x in ((1, 0), (3, 2)):
        sc = paper.with_overrides({"sim.duration": 0.03, "sim.wrench_delay_steps": d_F,
                                   "sim.state_delay_steps": d_x})
        spy = Spy()
        res = simulate(sc, controller=spy)
        plant = MultiArmSystem.from_scenario(sc)
        _, F_e0 = plant.accel_and_forces(tuple(sc.initial.x), tuple(sc.initial.xdot), [(0.0, 0.0)] * 2)
        ref = Reference(sc.reference)
        for k, (t_m, F_m, x_d) in enumerate(spy.seen):
            want = k - d_F
            expect = F_e0 if want < 0 else [tuple(f) for f in res.F_e[want]]
            assert F_m == [tuple(f) for f in expect], (d_F, k)
            assert t_m == max(k - d_x, 0) * sc.sim.dt
            assert x_d == ref.sample(t_m).x  # the reference at the state's time
        assert not math.isclose(res.F_e[0, 0, 1], res.F_e[-1, 0, 1])  # the wrench did change
