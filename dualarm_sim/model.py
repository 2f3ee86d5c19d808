"""k planar arms rigidly holding one point-mass object: the closed chain of eqs. (1)-(14).

Coordinates are the object's position x = p_WO (world frame W, metres). Each arm i grasps
the object at p_WG_i = x + r_OG_i, so J_o = [I; I; ...; I] (eq. 10) and
(J_o^T)^+ = J_o / k. Joint angles come from inverse kinematics at every evaluation, so
the grasp constraint cannot drift.

Per arm, with J_i invertible (the paper's assumption 2):

- q_i = IK(x + r_i), qdot_i = J_i^-1 xdot                                   (eq. 11)
- qddot_i = J_i^-1 (xddot - Jdot_i qdot_i)                                  (eq. 12)
- M_i = J_i^-T D_i J_i^-1, Ct_i = J_i^-T (C_i - D_i J_i^-1 Jdot_i) J_i^-1, gt_i = J_i^-T G_i

so that the closed chain of eq. (14) reads

    D_a xddot + C_a xdot + G_a + F_fric = tau_a,
    D_a = D_o + sum M_i,  C_a = C_o + sum Ct_i,  G_a = G_o + sum gt_i,  tau_a = sum J_i^-T tau_i,

which is the paper's D_a = J_o^T J_e^-T Dbar etc. after J_o^T J_e^-T J_e^T (J_o^T)^+ = I.
The contact force each end effector applies to the object follows from the arm's own
equation (1) with the motion actually taken:

    F_e_i = J_i^-T (tau_i - D_i qddot_i - C_i qdot_i - G_i - F_i)

and its internal part is F_I = F_e - (J_o^T)^+ F_o (eq. 7), with F_o = sum F_e_i (eq. 6).
"""

from __future__ import annotations

import math
from math import cos, sin

import numpy as np

from .arm import PlanarArm, friction_force
from .errors import WorkspaceError
from .params import FrictionParams, ObjectParams, Scenario


# Layout of the per-arm tuples of PlanarArm.object_terms (floats, for the hot path).
J11, J12, J21, J22, JI_A, JI_B, JI_C, JI_D, M11, M12, M22, CT11, CT12, CT21, CT22, GT1, GT2, FT1, FT2, DET = range(20)


class MultiArmSystem:
    """The closed-chain plant: k arms and one object (eqs. 1-14).

    Parameters
    ----------
    arms : sequence of ArmParams
    obj : ObjectParams
    friction : FrictionParams
    min_sin_elbow : float
        Singularity threshold on |sin q_i2|.
    reference_point : (float, float)
        An object position used once to fix each arm's elbow branch ("up"/"down").
    """

    def __init__(self, arms, obj: ObjectParams, friction: FrictionParams,
                 min_sin_elbow: float = 1e-3, reference_point=(0.8, 0.8)):
        self.arms = [PlanarArm(a, i, min_sin_elbow) for i, a in enumerate(arms)]
        for arm in self.arms:
            arm.set_side(reference_point[0] + arm.rx)
        self.k = len(self.arms)
        self.obj = obj
        self.m_o = obj.mass
        self.g = obj.gravity
        self.friction = friction
        self._fr_joint = ((friction.viscous, friction.coulomb, friction.smoothing)
                          if friction.space == "joint" else None)
        self._fr_object = friction.space == "object" and (friction.viscous > 0.0 or friction.coulomb > 0.0)
        self._fr_object_args = (friction.viscous, friction.coulomb, friction.smoothing)
        # What _accel needs per arm, bound once: it runs k times per RK4 stage.
        self._plant_arms = [(arm.plant_terms, arm.rx, arm.ry) for arm in self.arms]

    @classmethod
    def from_scenario(cls, sc: Scenario, object_mass: float | None = None) -> "MultiArmSystem":
        obj = sc.object if object_mass is None else sc.object.replace(mass=object_mass)
        return cls(sc.arms, obj, sc.friction, sc.sim.min_sin_elbow, sc.reference.center)

    # ------------------------------------------------------------ kinematics
    def joint_state(self, x, xd):
        """Joint angles and rates of every arm for object state (x, xdot), eq. (11).

        Returns two lists of (q1, q2) and (dq1, dq2) tuples.
        """
        x0, x1 = x
        v0, v1 = xd
        qs, qds = [], []
        for arm in self.arms:
            q1, q2 = arm.ik(x0 + arm.rx, x1 + arm.ry)
            q12 = q1 + q2
            qs.append((q1, q2))
            qds.append(arm._joint_rates(cos(q1), sin(q1), cos(q12), sin(q12), v0, v1))
        return qs, qds

    # -------------------------------------------------------------- dynamics
    def _joint_friction(self):
        return self._fr_joint

    def terms_at(self, x, xd, g: float | None = None) -> list[tuple]:
        """Every arm's object-space terms (:meth:`PlanarArm.object_terms`) at object state (x, xdot)."""
        g = self.g if g is None else g
        fr = self._joint_friction()
        return [arm.object_terms_at_grasp(x[0] + arm.rx, x[1] + arm.ry, xd[0], xd[1], g, fr)
                for arm in self.arms]

    def terms_from_joints(self, qs, qds, g: float | None = None) -> list[tuple]:
        """Every arm's object-space terms from measured joint angles and rates."""
        g = self.g if g is None else g
        fr = self._joint_friction()
        out = []
        for arm, (q1, q2), (dq1, dq2) in zip(self.arms, qs, qds):
            q12 = q1 + q2
            trig = (cos(q1), sin(q1), cos(q2), sin(q2), cos(q12), sin(q12))
            out.append(arm.object_terms(trig, dq1, dq2, g, fr))
        return out

    def object_friction(self, xd) -> tuple[float, float]:
        """Friction on the object coordinates (zero when it acts on the joints)."""
        if not self._fr_object:
            return 0.0, 0.0
        fv, fc, fs = self._fr_object_args
        return friction_force(xd[0], fv, fc, fs), friction_force(xd[1], fv, fc, fs)

    def accel_and_forces(self, x, xd, tau, forces: bool = True):
        """Object acceleration and contact forces under joint torques ``tau``.

        Parameters
        ----------
        x, xd : sequence of 2 floats
            Object position (m) and velocity (m/s).
        tau : sequence of k sequences of 2 floats
            Joint torques per arm (N*m).

        Returns
        -------
        xdd : (float, float)
            Object acceleration (m/s^2) from eq. (14).
        F_e : list of (float, float)
            Force each end effector applies to the object (N), from eq. (1); None when
            ``forces`` is false (the inner RK4 stages skip it).
        """
        if not forces:
            return self._accel(x[0], x[1], xd[0], xd[1], tau, None), None
        pre = []
        xdd1, xdd2 = self._accel(x[0], x[1], xd[0], xd[1], tau, pre)
        F_e = [(e1 - M11 * xdd1 - M12 * xdd2, e2 - M12 * xdd1 - M22 * xdd2)
               for e1, e2, M11, M12, M22 in pre]
        return (xdd1, xdd2), F_e

    def _accel(self, x0, x1, v0, v1, tau, pre):
        """xddot of eq. (14) at the object state (x0, x1, v0, v1), as a pair of floats.

        D_a xddot = sum (J_i^-T tau_i - b_i) - G_o - F_fric with D_a = m_o I + sum M_i.
        Takes and returns flat floats, so the RK4 stages build no tuples. When ``pre``
        is a list, each arm's (J^-T tau - b, M) is appended to it, which is what the
        contact forces of :meth:`accel_and_forces` need.
        """
        m_o, g = self.m_o, self.g
        fr = self._fr_joint
        A11, A12, A22 = m_o, 0.0, m_o
        if self._fr_object:  # object_friction(), inline
            fv, fc, fs = self._fr_object_args
            r1 = -friction_force(v0, fv, fc, fs)
            r2 = -friction_force(v1, fv, fc, fs) - m_o * g
        else:
            r1, r2 = 0.0, -m_o * g
        for (plant_terms, rx, ry), (t1, t2) in zip(self._plant_arms, tau):
            a, b, c, d, M11, M12, M22, b1, b2 = plant_terms(x0 + rx, x1 + ry, v0, v1, g, fr)
            A11 += M11
            A12 += M12
            A22 += M22
            e1 = a * t1 + c * t2 - b1  # J^-T tau - b
            e2 = b * t1 + d * t2 - b2
            r1 += e1
            r2 += e2
            if pre is not None:
                pre.append((e1, e2, M11, M12, M22))
        det = A11 * A22 - A12 * A12
        return (A22 * r1 - A12 * r2) / det, (A11 * r2 - A12 * r1) / det

    @staticmethod
    def internal_force(F_e):
        """F_I = F_e - (J_o^T)^+ F_o with (J_o^T)^+ = J_o / k (eq. 7). Flat list of 2k floats.

        k is ``len(F_e)``; the controller uses this same function on the measured wrench.
        """
        k = len(F_e)
        mx = my = 0.0
        for fx, fy in F_e:
            mx += fx
            my += fy
        mx /= k
        my /= k
        out = []
        for fx, fy in F_e:
            out.append(fx - mx)
            out.append(fy - my)
        return out

    def closed_chain_matrices(self, x, xd):
        """D_a, C_a, G_a of eq. (14) as numpy arrays (for tests and users)."""
        terms = self.terms_at(x, xd)
        D = np.eye(2) * self.m_o
        C = np.zeros((2, 2))
        G = np.array([0.0, self.m_o * self.g])
        for T in terms:
            D += np.array([[T[M11], T[M12]], [T[M12], T[M22]]])
            C += np.array(T[CT11:CT22 + 1]).reshape(2, 2)
            G += np.array(T[GT1:GT2 + 1])
        return D, C, G

    def energy(self, x, xd) -> float:
        """Total kinetic plus potential energy of arms and object (J); potential zero at y = 0."""
        qs, qds = self.joint_state(x, xd)
        e = 0.5 * self.m_o * (xd[0] ** 2 + xd[1] ** 2) + self.m_o * self.g * x[1]
        for arm, q, qd in zip(self.arms, qs, qds):
            e += arm.energy(q[0], q[1], qd[0], qd[1], self.g)
        return e

    def check_reachable(self, x) -> None:
        """Raise :class:`WorkspaceError` if any arm cannot hold the object at x."""
        for arm in self.arms:
            arm.ik(x[0] + arm.rx, x[1] + arm.ry)


def rk4_step(system: MultiArmSystem, x, xd, tau, h: float):
    """One classical Runge-Kutta step of the closed chain with torques held constant.

    Returns
    -------
    x_new, xd_new : (float, float)
        The state after ``h`` seconds.
    F_e : list of (float, float)
        Contact forces at the start of the step (the first stage; no extra cost).
    """
    accel = system._accel
    x0, x1 = x
    v0, v1 = xd
    (a10, a11), F_e = system.accel_and_forces(x, xd, tau)
    hh = 0.5 * h
    k2v0, k2v1 = v0 + hh * a10, v1 + hh * a11
    a20, a21 = accel(x0 + hh * v0, x1 + hh * v1, k2v0, k2v1, tau, None)
    k3v0, k3v1 = v0 + hh * a20, v1 + hh * a21
    a30, a31 = accel(x0 + hh * k2v0, x1 + hh * k2v1, k3v0, k3v1, tau, None)
    k4v0, k4v1 = v0 + h * a30, v1 + h * a31
    a40, a41 = accel(x0 + h * k3v0, x1 + h * k3v1, k4v0, k4v1, tau, None)
    h6 = h / 6.0
    nx0 = x0 + h6 * (v0 + 2.0 * k2v0 + 2.0 * k3v0 + k4v0)
    nx1 = x1 + h6 * (v1 + 2.0 * k2v1 + 2.0 * k3v1 + k4v1)
    nv0 = v0 + h6 * (a10 + 2.0 * a20 + 2.0 * a30 + a40)
    nv1 = v1 + h6 * (a11 + 2.0 * a21 + 2.0 * a31 + a41)
    return (nx0, nx1), (nv0, nv1), F_e


__all__ = ["MultiArmSystem", "friction_force", "rk4_step", "WorkspaceError"]
