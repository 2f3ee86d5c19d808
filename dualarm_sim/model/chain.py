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

from math import cos, sin

import numpy as np

from dualarm_sim import jit
from dualarm_sim.errors import WorkspaceError
from dualarm_sim.model.arm import IK_OK, IK_WHAT, PlanarArm, friction_force
from dualarm_sim.model.chain_kernels import (arm_table, closed_chain_forces, closed_chain_joint_state,
                                             closed_chain_object_terms, closed_chain_step, internal_force_into)
from dualarm_sim.params.scenario import FrictionParams, ObjectParams, Scenario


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
    compiled : bool, optional
        Run the kernels compiled (numba) or as Python; default: compiled when numba is
        available (:mod:`dualarm_sim.jit`). The ROS nodes choose with
        ``graph.compiled_kernels``.
    """

    def __init__(self, arms, obj: ObjectParams, friction: FrictionParams,
                 min_sin_elbow: float = 1e-3, reference_point=(0.8, 0.8), compiled: bool | None = None):
        self.arms = [PlanarArm(a, i, min_sin_elbow) for i, a in enumerate(arms)]
        for arm in self.arms:
            arm.set_side(reference_point[0] + arm.rx)
        self.k = len(self.arms)
        self.reference_point = (float(reference_point[0]), float(reference_point[1]))
        self.obj = obj
        self.m_o = obj.mass
        self.g = obj.gravity
        self.friction = friction
        self._fr_joint = ((friction.viscous, friction.coulomb, friction.smoothing)
                          if friction.space == "joint" else None)
        self._fr_object = friction.space == "object" and (friction.viscous > 0.0 or friction.coulomb > 0.0)
        self._fr_object_args = (friction.viscous, friction.coulomb, friction.smoothing)
        # The kernels' arguments, bound once: per arm (IK constants, dynamics constants, grasp
        # offset), then m_o, g and the joint and object friction as (on, viscous, coulomb,
        # smoothing).
        fr = (friction.viscous, friction.coulomb, friction.smoothing)
        self.compiled = jit.ENABLED if compiled is None else bool(compiled) and jit.ENABLED
        c = self.compiled
        self._k_step, self._k_forces, self._k_joints, self._k_terms = (
            jit.compiled_form(f) if c else jit.python_form(f) for f in (closed_chain_step, closed_chain_forces,
                                                     closed_chain_joint_state, closed_chain_object_terms))
        self._kargs = (arm_table(self.arms, c),
                       float(self.m_o), float(self.g),
                       (1.0 if self._fr_joint else 0.0, *fr), (1.0 if self._fr_object else 0.0, *fr))
        self._buf = jit.scratch(4 + 11 * self.k, c)  # state, F_e, joint state, scratch: see the kernels
        self._tbuf = jit.scratch(20 * self.k, c)  # the controller's terms (terms_from_joints)
        self._tolist = (lambda b: b.tolist()) if c else (lambda b: b)

    @classmethod
    def from_scenario(cls, sc: Scenario, object_mass: float | None = None,
                      compiled: bool | None = None) -> "MultiArmSystem":
        obj = sc.object if object_mass is None else sc.object.replace(mass=object_mass)
        return cls(sc.arms, obj, sc.friction, sc.sim.min_sin_elbow, sc.reference.center, compiled)

    # ------------------------------------------------------------ kinematics
    def joint_state(self, x, xd):
        """Joint angles and rates of every arm for object state (x, xdot), eq. (11).

        Returns two lists of (q1, q2) and (dq1, dq2) tuples.
        """
        buf = self._buf
        status, arm = self._k_joints(self._kargs[0], x[0], x[1], xd[0], xd[1], buf, 0)
        if status != IK_OK:
            a = self.arms[arm]
            raise a.reach_error(x[0] + a.rx, x[1] + a.ry, IK_WHAT[status])
        return self._joints(self._tolist(buf), 0)

    def _joints(self, v, at: int):
        """(qs, qds) lists from a kernel buffer's joint block starting at ``at``."""
        qs, qds = [], []
        for i in range(at, at + 4 * self.k, 4):
            qs.append((v[i], v[i + 1]))
            qds.append((v[i + 2], v[i + 3]))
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
        if not self.compiled:  # Python: straight through the arms
            fr = self._joint_friction()
            out = []
            for arm, (q1, q2), (dq1, dq2) in zip(self.arms, qs, qds):
                q12 = q1 + q2
                trig = (cos(q1), sin(q1), cos(q2), sin(q2), cos(q12), sin(q12))
                out.append(arm.object_terms(trig, dq1, dq2, g, fr))
            return out
        buf = self._tbuf
        arm = self._k_terms(self._kargs[0], float(g), self._kargs[3], tuple(qs), tuple(qds), buf)
        if arm >= 0:
            a = self.arms[arm]
            raise a.reach_error(*a.fk(*qs[arm]), "is singular at")
        v = buf.tolist()
        return [tuple(v[i:i + 20]) for i in range(0, 20 * self.k, 20)]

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
            ``forces`` is false.
        """
        buf = self._buf
        status, arm = self._k_forces(*self._kargs, x[0], x[1], xd[0], xd[1], _flat(tau), buf)
        if status != IK_OK:
            self._raise(status, arm, buf)
        v = self._tolist(buf)
        F_e = [(v[i], v[i + 1]) for i in range(4, 4 + 2 * self.k, 2)] if forces else None
        return (v[0], v[1]), F_e

    def step(self, x, xd, tau, h: float, substeps: int = 1):
        """``substeps`` classical Runge-Kutta steps of ``h`` seconds with torques held constant.

        Returns
        -------
        x_new, xd_new : (float, float)
            The state after ``substeps * h`` seconds.
        F_e : list of (float, float)
            Contact forces at the start (the first stage; no extra cost).
        """
        return self.advance(x, xd, tau, h, substeps)[:3]

    def advance(self, x, xd, tau, h: float, substeps: int = 1):
        """:meth:`step`, and the joint state at the new state, from the same kernel call.

        Returns ``(x_new, xd_new, F_e, qs, qds)`` with ``qs, qds`` as from
        :meth:`joint_state`, or both None when the new state is out of reach (the next
        :meth:`joint_state` then raises the error, at the time it belongs to).
        """
        buf = self._buf
        status, arm = self._k_step(*self._kargs, x[0], x[1], xd[0], xd[1], _flat(tau), h, substeps, buf)
        if status != IK_OK and arm >= 0:
            self._raise(status, arm, buf)
        v = self._tolist(buf)
        k2 = 4 + 2 * self.k
        F_e = [(v[i], v[i + 1]) for i in range(4, k2, 2)]
        qs, qds = self._joints(v, k2) if status == IK_OK else (None, None)
        return (v[0], v[1]), (v[2], v[3]), F_e, qs, qds

    def warm_up(self, x=None) -> None:
        """Call every kernel once, at ``x`` (default: the reference point), and discard the results.

        With numba, a process's first call of each kernel loads it from the disk cache (or
        compiles it), and the very first call also sets numba's dispatch up: about 0.2 s in
        all. A real-time node calls this before its loop starts, so no tick pays for it.
        """
        x = self.reference_point if x is None else (float(x[0]), float(x[1]))
        xd = (0.0, 0.0)
        zero = [(0.0, 0.0)] * self.k
        qs, qds = self.joint_state(x, xd)
        self.accel_and_forces(x, xd, zero)
        self.advance(x, xd, zero, 1e-4, 1)
        self.terms_from_joints(qs, qds)

    def _raise(self, status, arm, buf):
        """The kernels' IK failure (status, arm; the grasp point in buf[0:2]) as a WorkspaceError."""
        raise self.arms[arm].reach_error(float(buf[0]), float(buf[1]), IK_WHAT[status])

    @staticmethod
    def internal_force(F_e):
        """F_I = F_e - (J_o^T)^+ F_o with (J_o^T)^+ = J_o / k (eq. 7, :func:`internal_force_into`).
        Flat list of 2k floats; k is ``len(F_e)``."""
        out = [0.0] * (2 * len(F_e))
        internal_force_into(F_e, len(F_e), out)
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
    return system.step(x, xd, tau, h, 1)


def _flat(tau) -> tuple:
    """Torques as one flat tuple of 2k floats, the kernels' form."""
    out = ()
    for t0, t1 in tau:
        out += (float(t0), float(t1))
    return out


__all__ = ["MultiArmSystem", "friction_force", "rk4_step", "WorkspaceError"]
