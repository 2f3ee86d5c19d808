"""Safe behaviour when commands stop, and workspace checks of whole trajectories.

- :func:`safe_hold_torques`: gravity compensation plus damping (eq. 1 at rest);
- :class:`SafeHoldSupervisor`: the plant's watchdog, which picks each period's torque
  (the held command, or the safe hold when commands stop) and reports what it did;
- :func:`validate_trajectory`: every arm can hold the object along the reference.
"""

from __future__ import annotations

import math
from collections import deque

from dualarm_sim.errors import WorkspaceError


def safe_hold_torques(model, qs, qds, damping: float):
    """Gravity compensation plus joint damping: what a drive does when its commands stop.

    tau_i = G_i(q_i) + J_i^T (G_o / k) - damping * qdot_i, so that the arms carry their own
    weight and an equal share of the object's, and any motion decays (eq. 1 with
    qddot = 0 at rest).

    Parameters
    ----------
    model : MultiArmSystem
    qs, qds : sequence of k pairs
        Joint angles (rad) and rates (rad/s).
    damping : float
        Joint damping (N*m*s/rad).

    Returns
    -------
    list of k (tau_1, tau_2) pairs, N*m
    """
    share = model.m_o * model.g / model.k  # G_o = (0, m_o g) split evenly
    out = []
    for arm, (q1, q2), (dq1, dq2) in zip(model.arms, qs, qds):
        t = arm.terms(q1, q2, 0.0, 0.0, model.g)
        G1, G2, J21, J22 = t[7], t[8], t[11], t[12]
        out.append((G1 + J21 * share - damping * dq1, G2 + J22 * share - damping * dq2))
    return out


#: Events of :class:`SafeHoldSupervisor` (its ``event`` after a :meth:`~SafeHoldSupervisor.select`).
ENGAGED = "engaged"
RESUMED = "resumed"


class SafeHoldState:
    """The memory of :class:`SafeHoldSupervisor`: mode, counts and the ticks it logged.

    Attributes
    ----------
    holding : bool
        In the safe hold (the watchdog expired and no command has come back yet).
    engagements : int
        Times the safe hold began.
    hold_steps : int
        Periods run in the safe hold (not counting the silent hold before the first command).
    late : int
        Periods run on a late command, one that answers an older state than the period's.
    hold_from : tuple of 2 floats or None
        Object position p_WO (m) when the last safe hold began.
    hold_started_s : float or None
        Plant time (s) the last safe hold began.
    last_command_s : float or None
        Plant time (s) of the state the last command before that hold answered (None: none
        had come).
    moved_at_resume_m : float
        How far the object was from ``hold_from`` when commands last resumed (m).
    late_ticks, hold_ticks : deque of int
        The ticks run on a late command and in the safe hold (the newest ``keep``).
    event : str or None
        What the last ``select`` did: :data:`ENGAGED`, :data:`RESUMED` or None.
    event_tick : int
        The tick of the last event.
    """

    def __init__(self, keep: int):
        self.late_ticks = deque(maxlen=keep)
        self.hold_ticks = deque(maxlen=keep)
        self.reset()

    def reset(self) -> None:
        self.holding = False
        self.engagements = 0
        self.hold_steps = 0
        self.late = 0
        self.hold_from = None
        self.hold_started_s = None
        self.last_command_s = None
        self.moved_at_resume_m = 0.0
        self.late_ticks.clear()
        self.hold_ticks.clear()
        self.event = None
        self.event_tick = 0


class SafeHoldSupervisor:
    """The drive-side watchdog: the torque of each control period, the held command or the safe hold.

    Period k (plant time t_k = k dt) runs on the held command (k_c, tau_c), the newest valid
    command, which answers the state of tick k_c, with N = max(1, round(watchdog_timeout / dt)):

    - k - k_c <= N: tau_c (zero-order hold). If k_c < k the command is *late* (it answers
      an older state): counted in ``late`` and the tick kept in ``late_ticks``.
    - no command yet and k <= N: the safe hold at full damping, silently. The watchdog
      counts from plant time 0 as from a command, so a controller that starts with the
      plant raises no alarm.
    - otherwise: the safe hold, :func:`safe_hold_torques` with the damping ramped from 10 %
      to full over ``hold_ramp`` from the tick it began (a drive's soft stop: a brief gap
      in commands barely disturbs the motion). The first such period is the event
      :data:`ENGAGED`; the first commanded period after it is :data:`RESUMED`.

    Time comes in as the tick; the supervisor never reads a clock. :meth:`select` runs in
    the plant's 1 kHz tick: it formats no text and, on a fresh command, allocates nothing;
    the caller logs an event's :meth:`message` when it can (``dualarm_ros`` as idle work).

    Parameters
    ----------
    model : MultiArmSystem
        The plant, for the joint state and the gravity terms of the hold.
    dt : float
        Control period (s).
    watchdog_timeout : float
        Age of the held command (s of plant time) beyond which the hold engages.
    hold_damping : float
        Full joint damping of the hold (N*m*s/rad).
    hold_ramp : float
        Time (s) over which the damping ramps from 10 % to full; 0 = full at once.
    keep : int
        How many ticks ``late_ticks`` and ``hold_ticks`` keep.

    Examples
    --------
    >>> from dualarm_sim import load_scenario
    >>> from dualarm_sim.model.chain import MultiArmSystem
    >>> sc = load_scenario("paper")
    >>> sup = SafeHoldSupervisor.from_scenario(MultiArmSystem.from_scenario(sc), sc)
    >>> x, xd, tau = sc.initial.x, sc.initial.xdot, [(1.0, 2.0), (3.0, 4.0)]
    >>> sup.select(5, (5, tau), x, xd) is tau, sup.event
    (True, None)
    >>> _ = sup.select(16, (5, tau), x, xd); sup.event, sup.state.holding
    ('engaged', True)
    >>> sup.message()
    'no valid command for 10 periods at t = 0.016 s: safe hold (gravity compensation + damping)'
    """

    def __init__(self, model, dt: float, watchdog_timeout: float, hold_damping: float,
                 hold_ramp: float, keep: int = 5000):
        self.model = model
        self.dt = dt
        self.timeout_steps = max(1, int(round(watchdog_timeout / dt)))
        self.hold_damping = hold_damping
        self.hold_ramp = hold_ramp
        self.state = SafeHoldState(keep)

    @classmethod
    def from_scenario(cls, model, sc, keep: int = 5000) -> "SafeHoldSupervisor":
        """With ``sc.sim.dt`` and ``graph.watchdog_timeout``, ``hold_damping``, ``hold_ramp``."""
        g = sc.graph
        return cls(model, sc.sim.dt, g.watchdog_timeout, g.hold_damping, g.hold_ramp, keep)

    def reset(self) -> None:
        self.state.reset()

    @property
    def event(self):
        """What the last :meth:`select` did: :data:`ENGAGED`, :data:`RESUMED` or None."""
        return self.state.event

    def select(self, k: int, command, x, xd):
        """The torque for period k.

        Parameters
        ----------
        k : int
            The period (tick), plant time k dt.
        command : (int, list of k pairs) or None
            The held command: the tick of the state it answers and its torques (N*m).
        x, xd : sequence of 2 floats
            Object position p_WO (m) and velocity (m/s) at t_k.

        Returns
        -------
        list of k (tau_1, tau_2) pairs, N*m
            The command's own list when it is used.
        """
        st = self.state
        st.event = None
        if command is not None and k - command[0] <= self.timeout_steps:
            if st.holding:
                st.holding = False
                st.moved_at_resume_m = self.moved_m(x)
                st.event = RESUMED
                st.event_tick = k
            if command[0] < k:
                st.late += 1
                st.late_ticks.append(k)
            return command[1]
        model = self.model
        if command is None and k <= self.timeout_steps:
            qs, qds = model.joint_state(x, xd)
            return safe_hold_torques(model, qs, qds, self.hold_damping)
        if not st.holding:
            st.holding = True
            st.engagements += 1
            st.hold_from = x
            st.hold_started_s = k * self.dt
            st.last_command_s = None if command is None else command[0] * self.dt
            st.event = ENGAGED
            st.event_tick = k
        st.hold_steps += 1
        st.hold_ticks.append(k)
        qs, qds = model.joint_state(x, xd)
        ramp = (1.0 if self.hold_ramp <= 0
                else min(1.0, 0.1 + 0.9 * (k * self.dt - st.hold_started_s) / self.hold_ramp))
        return safe_hold_torques(model, qs, qds, self.hold_damping * ramp)

    def moved_m(self, x) -> float:
        """How far x (m) is from where the last safe hold began (m); 0 before any hold."""
        h = self.state.hold_from
        if h is None:
            return 0.0
        return ((x[0] - h[0]) ** 2 + (x[1] - h[1]) ** 2) ** 0.5

    def message(self) -> str | None:
        """The log line for the last event, or None (format it outside the hot path if you can)."""
        st = self.state
        t = st.event_tick * self.dt
        if st.event == ENGAGED:
            return (f"no valid command for {self.timeout_steps} periods at t = {t:.3f} s: "
                    "safe hold (gravity compensation + damping)")
        if st.event == RESUMED:
            return (f"commands resumed at t = {t:.3f} s; leaving safe hold "
                    f"(the object moved {st.moved_at_resume_m * 1e3:.2f} mm during it)")
        return None


def validate_trajectory(model, reference, duration: float, step: float = 0.01) -> None:
    """Check that every arm can hold the object along x_d(t) for t in [0, duration].

    Raises
    ------
    WorkspaceError
        Naming the time, the desired object position, the arm, its grasp point and reach.
    """
    n = int(math.ceil(duration / step))
    for i in range(n + 1):
        t = min(i * step, duration)
        x = reference.position(t)
        try:
            model.check_reachable(x)
        except WorkspaceError as err:
            raise WorkspaceError(f"reference at t = {t:.3f} s, x_d = ({x[0]:.4f}, {x[1]:.4f}) m: {err}",
                                 err.arm, err.point, err.reach) from None
