"""The controller's inputs paired by tick: one rule for the offline simulator and the ROS node.

What the controller of tick k (t_k = k dt) sees (``simulate``'s timing, step 1):

- the state of tick ``max(k - sim.state_delay_steps, 0)``;
- every arm's wrench sample of tick ``max(k - sim.wrench_delay_steps, -1)``, F_e of
  eq. (7) as the F/T sensors report it. The sample of tick j is taken right after tick
  j's command took effect, so it reflects tau_j: the one-period-old wrench of the
  internal-force law (eq. 23, see :mod:`dualarm_sim.control.controllers`). Tick -1 is the arms
  holding the object at rest under zero torque before t = 0: every tick before the start
  pairs with it;
- the reference evaluated at the state's time (not at t_k), so that x_e = x - x_d (eq. 15)
  compares a state with the reference of the same instant.

:class:`InputBuffer` keeps the samples by the tick they were taken at and answers with
that rule, *exact* (the sample of that tick, or nothing: the offline loop and the
sim-clock graph, which wait for it) or *newest older* (the newest sample at or before that
tick: the wall-clock node, which must answer on time; the older ones it used are counted
as ``stale_wrench``).

The reference is not in the buffer. It is not sampled data paired by tick but a function
of time, known ahead: offline :class:`~dualarm_sim.reference.trajectory.Reference` evaluates it in
closed form at any t (buffering it per tick would add a copy and a lookup to each step of
the offline loop and pair nothing), and the node receives it in windows that reach
``graph.reference_horizon`` ahead, each covering many ticks and interpolated between its
knots. The one rule that ties it to the buffer, "at the state's time", is the state's
tick that the buffer returns. :class:`StreamedReference` gathers the node's windows behind
the same ``sample(t)`` as ``Reference``, so both sides call ``reference.sample(t_state)``.

>>> buf = InputBuffer(n_arms=2, wrench_delay_steps=1)
>>> for arm in (0, 1):                               # at rest before t = 0, arm by arm
...     _ = buf.add_wrench(arm, -1, (0.0, 9.8))
>>> buf.wrench_for(0)
[(0.0, 9.8), (0.0, 9.8)]
>>> buf.add_wrench(0, 0, (1.0, 9.0)), buf.add_wrench(0, 0, (1.0, 9.0))
('added', 'duplicate')
>>> buf.wrench_for(1) is None                # arm 2's sample of tick 0 is not in yet
True
>>> buf.wrench_for(1, exact=False), buf.stale_wrench  # on the wall clock: the older row
([(0.0, 9.8), (0.0, 9.8)], 1)
>>> buf.add_wrench(1, 0, (-1.0, 9.0)), buf.wrench_for(1)  # now the row of tick 0 is whole
('added', [(1.0, 9.0), (-1.0, 9.0)])
"""

from __future__ import annotations

import math

from dualarm_sim.control.signals import ReferenceSample
from dualarm_sim.reference.trajectory import SampledTrajectory

#: What :meth:`InputBuffer.add_wrench` and :meth:`InputBuffer.add_state` did with a sample.
ADDED = "added"
DUPLICATE = "duplicate"  # the newest tick offered again: ignored
STALE = "stale"          # older than the newest (or a state before t = 0): refused


class InputBuffer:
    """Samples of the state and of the arms' wrench, keyed by tick, and the pairing rule.

    A wrench sample is a *row*: every arm's force at one tick. The offline plant gives a
    row at once (:meth:`add_wrenches`); the ROS node receives each arm on its own topic
    (:meth:`add_wrench`) and a row is complete when every arm's sample of that tick is in.
    Lookups answer with complete rows only, so the controller never mixes arms sampled at
    different ticks: the internal force F_I (eq. 7) of such a mix would be an artefact of
    the arrival order, not of the grasp.

    A buffer is fed one way: rows, or arm by arm. Each kind of sample sits in a ring of
    ``keep`` slots indexed by tick modulo ``keep``: samples are kept as given (only the
    node's rows are assembled), and adding or looking one up costs the same however long
    the run.

    Parameters
    ----------
    n_arms : int
        k, the number of arms (forces per row).
    wrench_delay_steps : int
        d_F >= 1: tick k pairs with the wrench row of tick max(k - d_F, -1).
    state_delay_steps : int
        d_x >= 0: tick k sees the state of tick max(k - d_x, 0). The ROS graph passes 0:
        there the state's age is the real transport's.
    keep : int
        Samples held per ring (at least each delay plus one: what exact lookups need).

    Attributes
    ----------
    newest_state : (int, object) or None
        The newest state's tick and value.
    newest_wrench : int or None
        The tick of the newest complete wrench row.
    stale_wrench : int
        Newest-older lookups answered with a row older than the rule asks for.
    """

    def __init__(self, n_arms: int, wrench_delay_steps: int, state_delay_steps: int = 0,
                 keep: int = 64):
        if wrench_delay_steps < 1 or state_delay_steps < 0:
            raise ValueError(f"wrench_delay_steps = {wrench_delay_steps} (allowed >= 1) and "
                             f"state_delay_steps = {state_delay_steps} (allowed >= 0)")
        self.n_arms = n_arms
        self.wrench_delay_steps = wrench_delay_steps
        self.state_delay_steps = state_delay_steps
        self.keep = max(keep, wrench_delay_steps + 1, state_delay_steps + 1)
        self.reset()

    def reset(self) -> None:
        n, k = self.keep, self.n_arms
        self._row_tick = [None] * n   # the tick of the complete row each slot holds
        self._rows = [None] * n
        self.newest_wrench = None
        self._arm_tick = [[None] * n for _ in range(k)]  # rows being assembled, per arm
        self._arm_val = [[None] * n for _ in range(k)]
        self._arm_newest = [None] * k
        self._s_tick = [None] * n
        self._s_val = [None] * n
        self.newest_state = None
        self.stale_wrench = 0

    # ---------------------------------------------------------------- the rule
    def wrench_tick(self, k: int) -> int:
        """The tick of the wrench row tick k pairs with: max(k - d_F, -1)."""
        j = k - self.wrench_delay_steps
        return j if j > -1 else -1

    def state_tick(self, k: int) -> int:
        """The tick of the state tick k sees: max(k - d_x, 0)."""
        j = k - self.state_delay_steps
        return j if j > 0 else 0

    # ---------------------------------------------------------------- wrench
    def add_wrenches(self, k: int, F_e) -> None:
        """The row of tick k at once (the offline plant; ticks rise by one).

        F_e : list of k (F_x, F_y) pairs (N, world frame), kept as given: lookups return
        this very list.
        """
        j = k % self.keep
        self._rows[j] = F_e
        self._row_tick[j] = k
        self.newest_wrench = k

    def add_wrench(self, arm: int, k: int, F) -> str:
        """Arm ``arm``'s sample of tick k (F: (F_x, F_y) in N, world frame).

        Returns :data:`ADDED`, :data:`DUPLICATE` (tick k is this arm's newest already) or
        :data:`STALE` (older than its newest; refused). The row of tick k is complete, and
        found by lookups, once every arm's sample of tick k is in.
        """
        newest = self._arm_newest[arm]
        if newest is not None:
            if k == newest:
                return DUPLICATE
            if k < newest:
                return STALE
        j = k % self.keep
        self._arm_tick[arm][j] = k
        self._arm_val[arm][j] = F
        self._arm_newest[arm] = k
        for ticks in self._arm_tick:
            if ticks[j] != k:
                return ADDED
        self._rows[j] = [vals[j] for vals in self._arm_val]
        self._row_tick[j] = k
        if self.newest_wrench is None or k > self.newest_wrench:
            self.newest_wrench = k
        return ADDED

    def wrench_in(self, k: int) -> bool:
        """Whether the row tick k pairs with, or a newer one, is complete."""
        newest = self.newest_wrench
        return newest is not None and newest >= self.wrench_tick(k)

    def wrench_for(self, k: int, exact: bool = True):
        """The wrench row tick k pairs with (:meth:`wrench_tick`).

        With ``exact`` that very row, or None. Otherwise the newest complete row at or
        before it (counted in ``stale_wrench`` when older), or None if there is none within
        ``keep`` ticks.

        Returns
        -------
        list of k (F_x, F_y) pairs (N), not to be modified, or None
        """
        want = k - self.wrench_delay_steps  # wrench_tick(k), inline: once per offline step
        if want < -1:
            want = -1
        n = self.keep
        j = want % n
        if self._row_tick[j] == want:
            return self._rows[j]
        newest = self.newest_wrench
        if exact or newest is None:
            return None
        row_tick = self._row_tick
        t = want if want < newest else newest
        oldest = newest - n  # slots at or below this tick have been overwritten
        while t > oldest:  # from the newest down: a slot holding tick t is the one wanted
            if row_tick[t % n] == t:
                if t != want:
                    self.stale_wrench += 1
                return self._rows[t % n]
            t -= 1
        return None

    # ---------------------------------------------------------------- state
    def add_state(self, k: int, state) -> str:
        """Store the state of tick k (any value: the caller's tuple).

        Returns :data:`ADDED`, :data:`DUPLICATE` (tick k is the newest already) or
        :data:`STALE` (older than the newest, or before t = 0; refused).
        """
        st = self.newest_state
        if st is not None and k == st[0]:
            return DUPLICATE
        if k < 0 or (st is not None and k < st[0]):
            return STALE
        j = k % self.keep
        self._s_tick[j] = k
        self._s_val[j] = state
        self.newest_state = (k, state)
        return ADDED

    def state_for(self, k: int):
        """The state tick k sees (:meth:`state_tick`): ``(tick, value)``, or None if not held."""
        want = self.state_tick(k)
        j = want % self.keep
        if self._s_tick[j] != want:
            return None
        return want, self._s_val[j]

    def ready(self, k: int) -> bool:
        """Whether the state of tick k or newer is in, and every arm's wrench sample that the
        newest state pairs with (or a newer one)."""
        st = self.newest_state
        return st is not None and st[0] >= k and self.wrench_in(st[0])


class StreamedReference:
    """x_d, xdot_d, xddot_d and F_Id from the windows the reference node streams.

    The same ``sample(t)`` as :class:`~dualarm_sim.reference.trajectory.Reference`, for the times the
    windows cover: the trajectory from its knots (:class:`SampledTrajectory`: a knot's own
    values on the control grid), F_Id piecewise constant from its points.

    Parameters
    ----------
    dt : float
        The control period (s): the knots' spacing and the grid of the F_Id points.
    keep : float
        How long (s) superseded F_Id points are kept behind the newest tick computed.
    """

    def __init__(self, dt: float, keep: float = 2.0):
        self.dt = dt
        self.keep_ticks = int(keep / dt)
        self.trajectory = SampledTrajectory(dt)
        self.force = []  # [(tick, F_Id)], sorted by tick: F_Id from that tick on

    def add_trajectory(self, first_tick: int, knots: list) -> None:
        """Knots ``(x_d, xdot_d, xddot_d)`` of ticks ``first_tick, first_tick + 1, ...``."""
        self.trajectory.add_window(first_tick, knots)

    def add_internal_force(self, points: list, now_tick: int) -> None:
        """F_Id points ``(tick, F_Id)`` (sorted): a newer window replaces what it covers, a
        point equal to the one before it adds nothing, and points superseded more than
        ``keep`` before ``now_tick`` go."""
        if not points:
            return
        merged = [e for e in self.force if e[0] < points[0][0]]
        for e in points:
            if not merged or merged[-1][1] != e[1]:
                merged.append(e)
        horizon = now_tick - self.keep_ticks
        while len(merged) > 1 and merged[1][0] <= horizon:
            merged.pop(0)
        self.force = merged

    def internal_force(self, t: float):
        """F_Id at t (N, flat per arm), or None before the first point."""
        k = math.floor(t / self.dt + 1e-9)  # t on the grid, up to rounding: its own tick
        val = None
        for kk, v in self.force:
            if kk <= k:
                val = v
            else:
                break
        return val

    def covers(self, t: float) -> bool:
        """Whether both the trajectory and F_Id are known at t."""
        return self.trajectory.covers(t) and self.internal_force(t) is not None

    @property
    def covered_until(self) -> float:
        """The last time the trajectory's knots reach (s; -inf before any)."""
        return self.trajectory.end_time

    def sample(self, t: float) -> ReferenceSample:
        """The reference at t; raises LookupError outside what the windows cover."""
        x, xd, xdd = self.trajectory.state(t)
        F_Id = self.internal_force(t)
        if F_Id is None:
            raise LookupError(f"no F_Id point at or before t = {t:.6f} s")
        return ReferenceSample(x, xd, xdd, F_Id)
