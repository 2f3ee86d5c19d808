"""Desired object trajectories x_d(t) and desired internal force F_Id(t).

Kinds (``ReferenceParams.kind``):

- ``cosine``: x_d,j(t) = c_j + A_j cos(omega t + phi_j); the paper's sec. 4 is
  c = 0.8 m, A = 0.3 m, omega = 1 rad/s, phi = 0 on both axes.
- ``circle``: a circle of radius r about the centre, starting at angle 0.
- ``waypoints``: quintic segments at rest through each waypoint (zero velocity and
  acceleration at every waypoint), then holds the last one.

>>> ref = Reference(ReferenceParams())
>>> r = ref.sample(0.0)
>>> r.x, r.xd, r.F_Id
((1.1, 1.1), (-0.0, -0.0), (5.0, 5.0, -5.0, -5.0))
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_sim import jit
from dualarm_sim.control.signals import ReferenceSample
from dualarm_sim.jit import inline
from dualarm_sim.params.scenario import ReferenceParams

#: Codes of ``ReferenceParams.kind`` in :func:`reference_state`.
KINDS = ("cosine", "circle", "waypoints")


class Reference:
    """Evaluates x_d, xdot_d, xddot_d and F_Id at any time (s).

    Parameters
    ----------
    params : ReferenceParams
    """

    def __init__(self, params: ReferenceParams):
        self.params = params
        wp = params.waypoints
        if params.kind == "waypoints" and (len(wp) < 4 or len(wp) % 2):
            from dualarm_sim.errors import ParameterError
            raise ParameterError(f"reference.waypoints = {list(wp)!r} has length {len(wp)}: "
                                 "allowed an even length of at least 4 (x0, y0, x1, y1, ...)")
        self._points = [(wp[i], wp[i + 1]) for i in range(0, len(wp) - 1, 2)]
        p = params
        self._kind = float(KINDS.index(p.kind))
        # The kind's constants, one tuple of 8 floats for reference_state.
        if p.kind == "cosine":
            args = (*p.center, *p.amplitude, p.omega, *p.phase, 0.0)
        elif p.kind == "circle":
            args = (*p.center, p.radius, p.omega, 0.0, 0.0, 0.0, 0.0)
        else:
            args = (p.segment_time, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._args = tuple(float(v) for v in args)

    @property
    def end_time(self) -> float:
        """Time after which a waypoint reference holds still (inf for periodic kinds)."""
        if self.params.kind == "waypoints":
            return self.params.segment_time * (len(self._points) - 1)
        return math.inf

    def position(self, t: float) -> tuple[float, float]:
        return self.state(t)[0]

    def state(self, t: float):
        """(x_d, xdot_d, xddot_d) at time t, each a pair of floats (:func:`reference_state`)."""
        v = reference_state(self._kind, self._args, self._points, t)
        return (v[0], v[1]), (v[2], v[3]), (v[4], v[5])

    def table(self, n: int, dt: float, compiled: bool | None = None) -> np.ndarray:
        """x_d, xdot_d, xddot_d at t_j = j dt, j < n, as an (n, 6) array (m, m/s, m/s^2):
        :func:`reference_table`, compiled when ``compiled`` (default: numba available)."""
        out = np.zeros((n, 6))
        pts = np.array(self._points, dtype=float).reshape(-1, 2)
        use = jit.ENABLED if compiled is None else compiled and jit.ENABLED
        kern = jit.compiled_form(reference_table) if use else jit.python_form(reference_table)
        kern(self._kind, self._args, pts, n, float(dt), out)
        return out

    def internal_force_table(self, n: int, dt: float) -> np.ndarray:
        """F_Id at t_j = j dt, j < n, as an (n, 2k) array (N), as :meth:`internal_force` gives it."""
        p = self.params
        out = np.tile(np.asarray(p.F_Id, dtype=float), (n, 1))
        if p.F_Id_step_time > 0.0:
            out[np.arange(n) * dt >= p.F_Id_step_time] = np.asarray(p.F_Id_step, dtype=float)
        return out

    def internal_force(self, t: float) -> tuple:
        """F_Id(t), flat per arm (N); a step to ``F_Id_step`` at ``F_Id_step_time`` if set."""
        p = self.params
        if p.F_Id_step_time > 0.0 and t >= p.F_Id_step_time:
            return p.F_Id_step
        return p.F_Id

    def sample(self, t: float) -> ReferenceSample:
        x, xd, xdd = self.state(t)
        return ReferenceSample(x, xd, xdd, self.internal_force(t))


@inline
def reference_state(kind, args, points, t):
    """x_d, xdot_d, xddot_d at t: ``(x1, x2, v1, v2, a1, a2)`` (m, m/s, m/s^2).

    ``kind`` is the index in :data:`KINDS`; ``args``: cosine (c1, c2, A1, A2, omega, phi1,
    phi2, -), circle (c1, c2, r, omega, -...), waypoints (segment_time, -...); ``points``:
    the waypoints, one (x, y) row each.
    """
    if kind == 0.0:
        # x_d,j = c_j + A_j cos(th_j), th_j = omega t + phi_j, and its two derivatives.
        c0, c1, A0, A1, w, phi0, phi1, _ = args
        w2 = w ** 2
        th0, th1 = w * t + phi0, w * t + phi1
        cos0, cos1 = math.cos(th0), math.cos(th1)
        return (c0 + A0 * cos0, c1 + A1 * cos1, -A0 * w * math.sin(th0), -A1 * w * math.sin(th1),
                -A0 * w2 * cos0, -A1 * w2 * cos1)
    if kind == 1.0:
        c0, c1, r, w, _, _, _, _ = args
        th = w * t
        c, s = math.cos(th), math.sin(th)
        return (c0 + r * c, c1 + r * s, -r * w * s, r * w * c, -r * w * w * c, -r * w * w * s)
    return _quintic(args[0], points, t)


@inline
def _quintic(T, pts, t):
    """Rest-to-rest quintic segments of ``T`` s through the waypoints ``pts``, then at rest."""
    nseg = len(pts) - 1
    i = min(max(int(t // T), 0), nseg - 1)
    tau = min(max((t - i * T) / T, 0.0), 1.0)
    # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (math.pow: the same libm pow compiled or not).
    s = math.pow(tau, 3.0) * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (T * T)
    if t >= T * nseg or t < 0.0:
        ds = dds = 0.0
    ax, ay = pts[i][0], pts[i][1]
    dx, dy = pts[i + 1][0] - ax, pts[i + 1][1] - ay
    return ax + s * dx, ay + s * dy, ds * dx, ds * dy, dds * dx, dds * dy


@jit.kernel
def reference_table(kind, args, points, n, dt, out):
    """:func:`reference_state` at t_j = j dt for j < n, into the rows of ``out`` (n, 6)."""
    for j in range(n):
        v = reference_state(kind, args, points, j * dt)
        for c in range(6):
            out[j, c] = v[c]


class SampledTrajectory:
    """x_d, xdot_d, xddot_d from knots on a regular grid t_j = j * spacing (as streamed).

    A time on a knot returns that knot's values unchanged (so a controller sampling at the
    control ticks sees exactly what :class:`Reference` computed); between knots the
    position is the quintic Hermite interpolant of the two knots' position, velocity and
    acceleration, which is exact for polynomials up to degree 5.

    Parameters
    ----------
    spacing : float
        Knot spacing (s).
    """

    def __init__(self, spacing: float):
        self.spacing = spacing
        self.first = None  # index of the first knot held
        self.knots: list = []  # (x, xd, xdd) per knot, consecutive indices from self.first

    def add_window(self, first_index: int, knots: list) -> None:
        """Merge knots ``first_index, first_index + 1, ...``; newer values replace older ones."""
        if self.first is None or first_index > self.first + len(self.knots) or first_index < self.first:
            self.first, self.knots = first_index, list(knots)
            return
        offset = first_index - self.first
        self.knots[offset:offset + len(knots)] = knots
        # Drop knots far in the past to bound memory (keep 2 s).
        keep = int(2.0 / self.spacing)
        if offset > keep:
            drop = offset - keep
            del self.knots[:drop]
            self.first += drop

    def covers(self, t: float) -> bool:
        if self.first is None:
            return False
        j = t / self.spacing
        return self.first <= j <= self.first + len(self.knots) - 1 + 1e-9

    @property
    def end_time(self) -> float:
        return -math.inf if self.first is None else (self.first + len(self.knots) - 1) * self.spacing

    def state(self, t: float):
        """(x_d, xdot_d, xddot_d) at t; raises LookupError outside the knots held."""
        if not self.covers(t):
            raise LookupError(f"reference does not cover t = {t:.6f} s (holds "
                              f"{'nothing' if self.first is None else f'[{self.first * self.spacing:.3f}, {self.end_time:.3f}] s'})")
        h = self.spacing
        jr = round(t / h)
        if abs(t / h - jr) < 1e-9:  # on a knot (up to rounding of t): its values, unchanged
            return self.knots[jr - self.first]
        j = int(math.floor(t / h))
        u = t / h - j
        (p0, v0, a0), (p1, v1, a1) = self.knots[j - self.first], self.knots[j + 1 - self.first]
        return tuple(zip(*[_hermite5(p0[c], v0[c], a0[c], p1[c], v1[c], a1[c], u, h) for c in range(2)]))


def _hermite5(p0, v0, a0, p1, v1, a1, u, h):
    """Quintic Hermite on [0, 1] scaled to step h: position, velocity, acceleration at u."""
    v0h, v1h, a0h, a1h = v0 * h, v1 * h, a0 * h * h, a1 * h * h
    c0, c1, c2 = p0, v0h, 0.5 * a0h
    c3 = 10 * (p1 - p0) - 6 * v0h - 4 * v1h - 1.5 * a0h + 0.5 * a1h
    c4 = -15 * (p1 - p0) + 8 * v0h + 7 * v1h + 1.5 * a0h - a1h
    c5 = 6 * (p1 - p0) - 3 * v0h - 3 * v1h - 0.5 * a0h + 0.5 * a1h
    p = c0 + u * (c1 + u * (c2 + u * (c3 + u * (c4 + u * c5))))
    dp = (c1 + u * (2 * c2 + u * (3 * c3 + u * (4 * c4 + u * 5 * c5)))) / h
    ddp = (2 * c2 + u * (6 * c3 + u * (12 * c4 + u * 20 * c5))) / (h * h)
    return p, dp, ddp
