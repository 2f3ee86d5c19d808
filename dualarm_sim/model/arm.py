"""A planar two-link arm with point masses at the link ends: the terms of paper sec. 4.

Angles follow the paper: ``q1`` is measured from the world x axis, ``q2`` is the elbow
angle relative to link 1, gravity acts along -y. Positions are in metres, angles in
radians, torques in N*m.

The hot path works on Python floats (two-by-two algebra is far cheaper unrolled than
through numpy at this size); the ``*_matrix`` helpers return numpy arrays of the same
quantities for tests, docs and users.

>>> arm = PlanarArm(ArmParams(base=(0.0, 0.0), elbow="up"))
>>> q = arm.ik(1.0, 1.0)
>>> [round(v, 12) for v in arm.fk(*q)]
[1.0, 1.0]
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_sim.errors import WorkspaceError
from dualarm_sim.jit import inline
from dualarm_sim.params.scenario import ArmParams


@inline
def friction_force(v: float, viscous: float, coulomb: float, smoothing: float) -> float:
    """Viscous plus Coulomb friction b v + c sgn(v) of paper sec. 4 (sgn(0) = 0).

    With ``smoothing > 0`` the sign becomes tanh(v / smoothing).
    """
    if smoothing > 0.0:
        return viscous * v + coulomb * math.tanh(v / smoothing)
    return viscous * v + (coulomb if v > 0.0 else -coulomb if v < 0.0 else 0.0)


# Status codes of the kernel-side kinematics (the Python side turns them into errors).
IK_OK, IK_UNREACHABLE, IK_SINGULAR = 0, 1, 2
IK_WHAT = {IK_UNREACHABLE: "cannot reach", IK_SINGULAR: "is singular at"}


@inline
def arm_terms(dyn, c1, s1, c2, s2, c12, s12, dq1, dq2, g):
    """The sec. 4 terms of one arm from (c, s) of q1, q2, q1 + q2: the one home of those formulas.

    D = [[l1^2 (m1 + m2) + l2^2 m2 + 2 l1 l2 m2 c2, l2^2 m2 + l1 l2 m2 c2], [., l2^2 m2]],
    C = l1 l2 m2 s2 [[-dq2, -(dq1 + dq2)], [dq1, 0]],
    G = g [l1 (m1 + m2) c1 + l2 m2 c12, l2 m2 c12],
    J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]] and Jdot = dJ/dt.
    ``dyn`` holds the arm's constant products (:meth:`PlanarArm._precompute`).

    Returns ``(D11, D12, D22, C11, C12, C21, C22, G1, G2, J11, J12, J21, J22, Jd11, Jd12,
    Jd21, Jd22)``.
    """
    l1, l2, nl1, nl2, a, D22, D11_0, a2, l2m2, l1m12 = dyn
    D12 = D22 + a * c2
    D11 = D11_0 + a2 * c2
    Cs = a * s2  # the paper's C_12
    w12 = dq1 + dq2
    G2 = l2m2 * g * c12
    J12, J22 = nl2 * s12, l2 * c12
    Jd12, Jd22 = nl2 * c12 * w12, nl2 * s12 * w12
    return (D11, D12, D22, -Cs * dq2, -Cs * w12, Cs * dq1, 0.0, l1m12 * g * c1 + G2, G2,
            nl1 * s1 + J12, J12, l1 * c1 + J22, J22,
            nl1 * c1 * dq1 + Jd12, Jd12, nl1 * s1 * dq1 + Jd22, Jd22)


@inline
def _elbow(ikc, px, py):
    """The elbow of the IK solution at (px, py): ``(status, dx, dy, d2, c2, s2)``.

    ``ikc`` = (bx, by, l1, l2, l1^2, l2^2, 2 l1 l2, sigma, min |sin q2|); (dx, dy) is the
    point from the base, d2 its squared distance, (c2, s2) the cosine and sine of q2 on
    the arm's branch. Status IK_UNREACHABLE outside the annulus (or NaN), IK_SINGULAR
    with |s2| below min_sin_elbow.
    """
    bx, by, l1, l2, l1l1, l2l2, l1l2x2, sigma, min_s = ikc
    dx, dy = px - bx, py - by
    d2 = dx * dx + dy * dy
    c2 = (d2 - l1l1 - l2l2) / l1l2x2
    if not (c2 <= 1.0 and c2 >= -1.0):  # also catches NaN
        return IK_UNREACHABLE, dx, dy, d2, 0.0, 0.0
    s2 = sigma * math.sqrt(1.0 - c2 * c2)
    if -min_s < s2 < min_s:  # |s2| < min_sin_elbow
        return IK_SINGULAR, dx, dy, d2, c2, 0.0
    return IK_OK, dx, dy, d2, c2, s2


@inline
def arm_ik(ikc, px, py):
    """Joint angles putting the end effector at (px, py) on the arm's elbow branch.

    Returns ``(status, q1, q2)``, status as from :func:`_elbow`.
    """
    status, dx, dy, d2, c2, s2 = _elbow(ikc, px, py)
    if status != IK_OK:
        return status, 0.0, 0.0
    l1, l2 = ikc[2], ikc[3]
    return IK_OK, math.atan2(dy, dx) - math.atan2(l2 * s2, l1 + l2 * c2), math.atan2(s2, c2)


@inline
def arm_ik_trig(ikc, px, py):
    """(status, c1, s1, c2, s2, c12, s12) of :func:`arm_ik`'s solution, without trigonometry."""
    status, dx, dy, d2, c2, s2 = _elbow(ikc, px, py)
    if status != IK_OK:
        return status, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    l1, l2 = ikc[2], ikc[3]
    k1, k2 = l1 + l2 * c2, l2 * s2  # q1 = atan2(dy, dx) - atan2(k2, k1), |(k1, k2)| = d
    c1 = (dx * k1 + dy * k2) / d2
    s1 = (dy * k1 - dx * k2) / d2
    return IK_OK, c1, s1, c2, s2, (dx - l1 * c1) / l2, (dy - l1 * s1) / l2


@inline
def arm_joint_rates(l1, l2, c1, s1, c12, s12, vx, vy):
    """qdot = J^-1 xdot (eq. 11) from (c, s) of q1 and q1 + q2, by Cramer's rule, as a pair."""
    J12, J22 = -l2 * s12, l2 * c12
    J11, J21 = -l1 * s1 + J12, l1 * c1 + J22
    det = J11 * J22 - J12 * J21
    return (J22 * vx - J12 * vy) / det, (-J21 * vx + J11 * vy) / det


@inline
def arm_plant_terms(ikc, dyn, px, py, vx, vy, g, frj):
    """What the plant's eq. (14) needs from one arm, for grasp point (px, py) at (vx, vy).

    The vector form of :func:`arm_object_terms`: instead of the matrix Ct it gives the
    bias b = J^-T (C qdot + G + F_i - D J^-1 Jdot qdot) = Ct xdot + gt + ft directly,
    which is all the plant integrates (the controller needs the matrix, for C_a xdot_r). ``frj`` = (on, viscous, coulomb,
    smoothing) of joint friction F_i (on = 0.0 when friction acts on the object).

    Returns
    -------
    tuple
        ``(status, a, b, c, d, M11, M12, M22, b1, b2)`` with J^-1 = [[a, b], [c, d]];
        status as in :func:`arm_ik` (the floats are zero unless it is IK_OK).
    """
    status, c1, s1, c2, s2, c12, s12 = arm_ik_trig(ikc, px, py)
    if status != IK_OK:
        return status, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    l1, l2 = ikc[2], ikc[3]
    # J from the trig values alone, then qdot = J^-1 xdot (eq. 11).
    J12, J22 = -l2 * s12, l2 * c12
    J11, J21 = -l1 * s1 + J12, l1 * c1 + J22
    det = J11 * J22 - J12 * J21
    a = J22 / det  # J^-1 = [[a, b], [c, d]]
    b = -J12 / det
    c = -J21 / det
    d = J11 / det
    dq1 = a * vx + b * vy
    dq2 = c * vx + d * vy
    (D11, D12, D22, C11, C12, C21, C22, G1, G2,
     _, _, _, _, Jd11, Jd12, Jd21, Jd22) = arm_terms(dyn, c1, s1, c2, s2, c12, s12, dq1, dq2, g)
    # h = C qdot + G + F_i - D J^-1 Jdot qdot, in joint space.
    jd1 = Jd11 * dq1 + Jd12 * dq2
    jd2 = Jd21 * dq1 + Jd22 * dq2
    r1, r2 = a * jd1 + b * jd2, c * jd1 + d * jd2  # J^-1 Jdot qdot
    h1 = C11 * dq1 + C12 * dq2 + G1 - (D11 * r1 + D12 * r2)
    h2 = C21 * dq1 + C22 * dq2 + G2 - (D12 * r1 + D22 * r2)
    if frj[0] != 0.0:
        h1 += friction_force(dq1, frj[1], frj[2], frj[3])
        h2 += friction_force(dq2, frj[1], frj[2], frj[3])
    DJ11, DJ12 = D11 * a + D12 * c, D11 * b + D12 * d
    DJ21, DJ22 = D12 * a + D22 * c, D12 * b + D22 * d
    return (IK_OK, a, b, c, d, a * DJ11 + c * DJ21, a * DJ12 + c * DJ22, b * DJ12 + d * DJ22,
            a * h1 + c * h2, b * h1 + d * h2)


@inline
def arm_object_terms(dyn, c1, s1, c2, s2, c12, s12, dq1, dq2, g, frj):
    """One arm's terms in object coordinates, for eq. (14) (:meth:`PlanarArm.object_terms`).

    M = J^-T D J^-1, Ct = J^-T (C - D J^-1 Jdot) J^-1, gt = J^-T G, ft = J^-T F_i, from
    (c, s) of the arm's angles, its joint rates and ``frj`` as in :func:`arm_plant_terms`.
    Returns ``(J11, J12, J21, J22, a, b, c, d, M11, M12, M22, Ct11, Ct12, Ct21, Ct22, gt1,
    gt2, ft1, ft2, det)`` with J^-1 = [[a, b], [c, d]]; the caller checks ``det`` against
    the singularity threshold (a non-finite or tiny det makes the rest meaningless).
    """
    (D11, D12, D22, C11, C12, C21, C22, G1, G2,
     J11, J12, J21, J22, Jd11, Jd12, Jd21, Jd22) = arm_terms(dyn, c1, s1, c2, s2, c12, s12, dq1, dq2, g)
    det = J11 * J22 - J12 * J21
    dv = det if det != 0.0 else math.nan  # singular: NaN terms, not a ZeroDivisionError
    a = J22 / dv  # J^-1 = [[a, b], [c, d]]
    b = -J12 / dv
    c = -J21 / dv
    d = J11 / dv
    DJ11, DJ12 = D11 * a + D12 * c, D11 * b + D12 * d
    DJ21, DJ22 = D12 * a + D22 * c, D12 * b + D22 * d
    M11 = a * DJ11 + c * DJ21
    M12 = a * DJ12 + c * DJ22
    M22 = b * DJ12 + d * DJ22
    K11 = C11 - (DJ11 * Jd11 + DJ12 * Jd21)
    K12 = C12 - (DJ11 * Jd12 + DJ12 * Jd22)
    K21 = C21 - (DJ21 * Jd11 + DJ22 * Jd21)
    K22 = C22 - (DJ21 * Jd12 + DJ22 * Jd22)
    KJ11, KJ12 = K11 * a + K12 * c, K11 * b + K12 * d
    KJ21, KJ22 = K21 * a + K22 * c, K21 * b + K22 * d
    ft1 = ft2 = 0.0
    if frj[0] != 0.0:
        f1 = friction_force(dq1, frj[1], frj[2], frj[3])
        f2 = friction_force(dq2, frj[1], frj[2], frj[3])
        ft1, ft2 = a * f1 + c * f2, b * f1 + d * f2
    return (J11, J12, J21, J22, a, b, c, d, M11, M12, M22,
            a * KJ11 + c * KJ21, a * KJ12 + c * KJ22, b * KJ11 + d * KJ21, b * KJ12 + d * KJ22,
            a * G1 + c * G2, b * G1 + d * G2, ft1, ft2, det)


class PlanarArm:
    """Kinematics and dynamics of one arm (paper sec. 4, eq. 1).

    Parameters
    ----------
    params : ArmParams
        Geometry and masses.
    index : int
        The arm's index in the system (0-based), used in error messages.
    min_sin_elbow : float
        ``|sin q2|`` below this counts as singular (J_i not invertible, eq. 11).
    """

    def __init__(self, params: ArmParams, index: int = 0, min_sin_elbow: float = 1e-3):
        self.params = params
        self.index = index
        self.bx, self.by = params.base
        self.l1, self.l2 = params.link_lengths
        self.m1, self.m2 = params.link_masses
        self.rx, self.ry = params.grasp_offset
        self.sigma = -1.0 if params.elbow == "up" else 1.0  # sign of sin q2; see set_side()
        self.min_sin_elbow = min_sin_elbow
        self.r_min = abs(self.l1 - self.l2)
        self.r_max = self.l1 + self.l2
        self._precompute()

    def _precompute(self) -> None:
        """Per-arm constants of the hot path, so that no call rebuilds l1*l2*m2 and the like.

        Each product is grouped exactly as the formulas in :func:`arm_terms` and
        :meth:`ik_trig` evaluate it, so precomputing does not change a single bit.
        """
        l1, l2, m1, m2 = self.l1, self.l2, self.m1, self.m2
        a = l1 * l2 * m2
        D22 = l2 * l2 * m2
        # (l1, l2, -l1, -l2, l1 l2 m2, l2^2 m2, D11 at c2 = 0, 2 l1 l2 m2, l2 m2, l1 (m1 + m2)):
        # see _terms.
        self._dyn = (l1, l2, -l1, -l2, a, D22, l1 * l1 * (m1 + m2) + D22, 2.0 * a, l2 * m2,
                     l1 * (m1 + m2))
        # (bx, by, l1, l2, l1^2, l2^2, 2 l1 l2, sigma, min |sin q2|): see ik_trig.
        self._ik = (self.bx, self.by, l1, l2, l1 * l1, l2 * l2, 2.0 * l1 * l2, self.sigma,
                    self.min_sin_elbow)
        self._det_min = self.min_sin_elbow * l1 * l2

    def set_side(self, grasp_x: float) -> None:
        """Fix the sign of sin(q2) for the elbow branch, given a grasp point's x.

        "up" means the elbow lies above the line from the base to the grasp point. With
        q1 from the x axis that is sin q2 < 0 when reaching right and sin q2 > 0 when
        reaching left, so the branch is fixed once from a representative grasp point.
        """
        reach_right = grasp_x >= self.bx
        up = self.params.elbow == "up"
        self.sigma = -1.0 if (up == reach_right) else 1.0
        self._precompute()

    # ---------------------------------------------------------------- kinematics
    def fk(self, q1: float, q2: float) -> tuple[float, float]:
        """End-effector position p_WE (eq. 8)."""
        q12 = q1 + q2
        return (self.bx + self.l1 * math.cos(q1) + self.l2 * math.cos(q12),
                self.by + self.l1 * math.sin(q1) + self.l2 * math.sin(q12))

    def _fk_trig(self, trig):
        c1, s1, _, _, c12, s12 = trig
        return (self.bx + self.l1 * c1 + self.l2 * c12, self.by + self.l1 * s1 + self.l2 * s12)

    def reach_error(self, px: float, py: float, what: str) -> WorkspaceError:
        d = math.hypot(px - self.bx, py - self.by)
        return WorkspaceError(
            f"arm {self.index + 1} (base ({self.bx:.3f}, {self.by:.3f}) m) {what} point "
            f"({px:.4f}, {py:.4f}) m: distance {d:.4f} m, reach [{self.r_min:.3f}, {self.r_max:.3f}] m "
            f"(singular when |sin q2| < {self.min_sin_elbow:g})",
            self.index, (px, py), (self.r_min, self.r_max))

    def ik(self, px: float, py: float) -> tuple[float, float]:
        """Joint angles that put the end effector at (px, py), on this arm's elbow branch.

        Raises
        ------
        WorkspaceError
            If the point is outside the reachable annulus, or the solution is singular.
        """
        status, q1, q2 = arm_ik(self._ik, px, py)
        if status != IK_OK:
            raise self.reach_error(px, py, IK_WHAT[status])
        return q1, q2

    def _joint_rates(self, c1, s1, c12, s12, vx, vy):
        """qdot = J^-1 xdot (eq. 11): :func:`arm_joint_rates` with this arm's links."""
        return arm_joint_rates(self.l1, self.l2, c1, s1, c12, s12, vx, vy)

    # ------------------------------------------------------------------ dynamics
    def terms(self, q1: float, q2: float, dq1: float, dq2: float, g: float):
        """The sec. 4 terms at one joint state, unrolled.

        Returns
        -------
        tuple
            ``(D11, D12, D22, C11, C12, C21, C22, G1, G2, J11, J12, J21, J22,
            Jd11, Jd12, Jd21, Jd22)``: mass matrix D_i (symmetric), Coriolis matrix
            C_i, gravity G_i, Jacobian J_i and its time derivative, all as printed in
            the paper's sec. 4.
        """
        q12 = q1 + q2
        return self._terms(math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2),
                           math.cos(q12), math.sin(q12), dq1, dq2, g)

    def _terms(self, c1, s1, c2, s2, c12, s12, dq1, dq2, g):
        """:meth:`terms` from (c, s) of q1, q2, q1 + q2 (:func:`arm_terms`)."""
        return arm_terms(self._dyn, c1, s1, c2, s2, c12, s12, dq1, dq2, g)

    def ik_trig(self, px: float, py: float):
        """(c1, s1, c2, s2, c12, s12) of the IK solution at (px, py), without trigonometry.

        Same branch and errors as :meth:`ik` (:func:`arm_ik_trig`).
        """
        status, c1, s1, c2, s2, c12, s12 = arm_ik_trig(self._ik, px, py)
        if status != IK_OK:
            raise self.reach_error(px, py, IK_WHAT[status])
        return c1, s1, c2, s2, c12, s12

    def object_terms_at_grasp(self, px, py, vx, vy, g, friction=None):
        """:meth:`object_terms` for the grasp point p_WG = (px, py) moving at (vx, vy).

        Joint angles come from IK and rates from qdot = J^-1 xdot (eq. 11).
        """
        trig = self.ik_trig(px, py)
        c1, s1, _, _, c12, s12 = trig
        dq1, dq2 = self._joint_rates(c1, s1, c12, s12, vx, vy)
        return self.object_terms(trig, dq1, dq2, g, friction)

    def object_terms(self, trig, dq1, dq2, g, friction=None):
        """This arm's terms in object coordinates, for eq. (14), from (c, s) of its angles.

        Parameters
        ----------
        trig : tuple
            ``(c1, s1, c2, s2, c12, s12)`` (see :meth:`ik_trig`).
        dq1, dq2 : float
            Joint rates (rad/s).
        g : float
            Gravity (m/s^2).
        friction : tuple (viscous, coulomb, smoothing) or None
            Joint friction F_i of eq. (1), or None when friction acts on the object.

        Returns
        -------
        tuple of 20 floats
            ``(J11, J12, J21, J22, a, b, c, d, M11, M12, M22, Ct11, Ct12, Ct21, Ct22,
            gt1, gt2, ft1, ft2, det)`` with J^-1 = [[a, b], [c, d]],
            M = J^-T D J^-1, Ct = J^-T (C - D J^-1 Jdot) J^-1, gt = J^-T G, ft = J^-T F_i.
        """
        frj = (0.0, 0.0, 0.0, 0.0) if friction is None else (1.0, *friction)
        T = arm_object_terms(self._dyn, *trig, dq1, dq2, g, frj)
        det, det_min = T[19], self._det_min
        if not (det >= det_min or det <= -det_min):  # |det| < min_sin_elbow l1 l2, or NaN
            raise self.reach_error(*self._fk_trig(trig), "is singular at")
        return T

    def energy(self, q1: float, q2: float, dq1: float, dq2: float, g: float) -> float:
        """Kinetic plus potential energy of the arm (J); potential is zero at y = 0."""
        D11, D12, D22 = self.terms(q1, q2, 0.0, 0.0, 0.0)[:3]
        ke = 0.5 * (D11 * dq1 * dq1 + 2.0 * D12 * dq1 * dq2 + D22 * dq2 * dq2)
        y1 = self.by + self.l1 * math.sin(q1)
        y2 = y1 + self.l2 * math.sin(q1 + q2)
        return ke + g * (self.m1 * y1 + self.m2 * y2)

    # ---------------------------------------------------------- numpy wrappers
    def mass_matrix(self, q) -> np.ndarray:
        """D_i(q), shape (2, 2), kg*m^2."""
        t = self.terms(q[0], q[1], 0.0, 0.0, 0.0)
        return np.array([[t[0], t[1]], [t[1], t[2]]])

    def coriolis_matrix(self, q, qdot) -> np.ndarray:
        """C_i(q, qdot), shape (2, 2), kg*m^2/s."""
        t = self.terms(q[0], q[1], qdot[0], qdot[1], 0.0)
        return np.array([[t[3], t[4]], [t[5], t[6]]])

    def gravity(self, q, g: float) -> np.ndarray:
        """G_i(q), shape (2,), N*m."""
        t = self.terms(q[0], q[1], 0.0, 0.0, g)
        return np.array([t[7], t[8]])

    def jacobian(self, q) -> np.ndarray:
        """J_i(q) = d p_WE / dq, shape (2, 2), m/rad."""
        t = self.terms(q[0], q[1], 0.0, 0.0, 0.0)
        return np.array([[t[9], t[10]], [t[11], t[12]]])

    def jacobian_dot(self, q, qdot) -> np.ndarray:
        """dJ_i/dt, shape (2, 2)."""
        t = self.terms(q[0], q[1], qdot[0], qdot[1], 0.0)
        return np.array([[t[13], t[14]], [t[15], t[16]]])
