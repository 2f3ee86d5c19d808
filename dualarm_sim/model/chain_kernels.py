"""The closed chain's hot path (eqs. 1, 7, 11, 14) in the form :func:`~dualarm_sim.jit.kernel`
compiles: tuples and floats in, a float buffer out, IK failures as ``(status, arm)`` with the
grasp point in ``buf[0:2]``.

:class:`~dualarm_sim.model.chain.MultiArmSystem` binds their arguments once and calls them;
the compiled closed loop (:mod:`dualarm_sim.simulation.closed_loop`) and the fuzzy controller's
step call them in place. Buffer layout (k arms): ``[0:4]`` x, xdot (or xddot); ``[4:4 + 2k]``
F_e; ``[4 + 2k:4 + 6k]`` the joint state, (q1, q2, dq1, dq2) per arm; ``[4 + 6k:4 + 11k]``
scratch for the contact forces.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_sim import jit
from dualarm_sim.jit import inline, kernel
from dualarm_sim.model.arm import IK_OK, arm_ik, arm_joint_rates, arm_object_terms, arm_plant_terms, friction_force


@inline
def internal_force_into(F_e, k, out):
    """F_I = F_e - (J_o^T)^+ F_o with (J_o^T)^+ = J_o / k (eq. 7) into ``out`` (flat 2k),
    the one home of eq. (7): :meth:`~dualarm_sim.model.chain.MultiArmSystem.internal_force`, the controller's
    step and the compiled loop call it; returns F_o = sum F_e (N)."""
    F0 = F1 = 0.0
    for fx, fy in F_e:
        F0 += fx
        F1 += fy
    mx = F0 / k
    my = F1 / k
    i = 0
    for fx, fy in F_e:
        out[i] = fx - mx
        out[i + 1] = fy - my
        i += 2
    return F0, F1


def arm_table(arms, compiled: bool):
    """The arms' constants as the kernels take them, one row per arm (:func:`arm_row`).

    Compiled: a (k, 21) numpy array (numba passes an array far faster than nested
    tuples). Python: tuples, as :func:`arm_row` of this process reads them (the rows
    themselves without numba, flat rows of 21 floats beside compiled kernels).
    """
    if not jit.ENABLED:
        return tuple((arm._ik, arm._dyn, arm.rx, arm.ry) for arm in arms)
    rows = [tuple(float(v) for v in (*arm._ik, *arm._dyn, arm.rx, arm.ry)) for arm in arms]
    return np.array(rows) if compiled else tuple(rows)


if jit.ENABLED:
    @inline
    def arm_row(A, i):
        """(IK constants, dynamics constants, rx, ry) of arm i from the table of :func:`arm_table`."""
        r = A[i]
        return ((r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]),
                (r[9], r[10], r[11], r[12], r[13], r[14], r[15], r[16], r[17], r[18]), r[19], r[20])
else:
    def arm_row(A, i):
        """(IK constants, dynamics constants, rx, ry) of arm i from the table of :func:`arm_table`."""
        return A[i]


@inline
def closed_chain_accel(arms, m_o, g, frj, fro, x0, x1, v0, v1, tau, buf, base):
    """xddot of eq. (14) at the object state (x0, x1, v0, v1): ``(status, arm, xdd1, xdd2)``.

    D_a xddot = sum (J_i^-T tau_i - b_i) - G_o - F_fric with D_a = m_o I + sum M_i.
    When ``base >= 0``, each arm's (J^-T tau - b, M11, M12, M22) goes to buf[base + 5 i:],
    which is what the contact forces need. On an IK failure the grasp point goes to
    buf[0:2].
    """
    A11, A12, A22 = m_o, 0.0, m_o
    if fro[0] != 0.0:  # friction on the object coordinates
        r1 = -friction_force(v0, fro[1], fro[2], fro[3])
        r2 = -friction_force(v1, fro[1], fro[2], fro[3]) - m_o * g
    else:
        r1, r2 = 0.0, -m_o * g
    for i in range(len(arms)):
        ikc, dyn, rx, ry = arm_row(arms, i)
        px, py = x0 + rx, x1 + ry
        status, a, b, c, d, M11, M12, M22, b1, b2 = arm_plant_terms(ikc, dyn, px, py, v0, v1, g, frj)
        if status != IK_OK:
            buf[0] = px
            buf[1] = py
            return status, i, 0.0, 0.0
        t1, t2 = tau[2 * i], tau[2 * i + 1]
        A11 += M11
        A12 += M12
        A22 += M22
        e1 = a * t1 + c * t2 - b1  # J^-T tau - b
        e2 = b * t1 + d * t2 - b2
        r1 += e1
        r2 += e2
        if base >= 0:
            j = base + 5 * i
            buf[j] = e1
            buf[j + 1] = e2
            buf[j + 2] = M11
            buf[j + 3] = M12
            buf[j + 4] = M22
    det = A11 * A22 - A12 * A12
    return IK_OK, -1, (A22 * r1 - A12 * r2) / det, (A11 * r2 - A12 * r1) / det


@inline
def contact_forces_into(k, xdd1, xdd2, buf, base, to):
    """F_e,i = J_i^-T tau_i - b_i - M_i xddot (eq. 1 in object coordinates) into buf[to:]."""
    for i in range(k):
        j = base + 5 * i
        buf[to + 2 * i] = buf[j] - buf[j + 2] * xdd1 - buf[j + 3] * xdd2
        buf[to + 2 * i + 1] = buf[j + 1] - buf[j + 3] * xdd1 - buf[j + 4] * xdd2


@kernel
def closed_chain_forces(arms, m_o, g, frj, fro, x0, x1, v0, v1, tau, buf):
    """xddot into buf[0:2] and the contact forces into buf[4:4 + 2k]; returns (status, arm)."""
    k = len(arms)
    base = 4 + 6 * k
    status, arm, a0, a1 = closed_chain_accel(arms, m_o, g, frj, fro, x0, x1, v0, v1, tau, buf, base)
    if status == IK_OK:
        buf[0] = a0
        buf[1] = a1
        contact_forces_into(k, a0, a1, buf, base, 4)
    return status, arm


@kernel
def closed_chain_step(arms, m_o, g, frj, fro, x0, x1, v0, v1, tau, h, substeps, buf):
    """``substeps`` RK4 steps of eq. (14); returns (status, arm).

    buf[0:4] gets the new (x, xdot), buf[4:4 + 2k] the contact forces at the start and
    buf[4 + 2k:4 + 6k] the joint state at the new (x, xdot): (status, -1) when that one
    is out of reach.
    """
    k = len(arms)
    base = 4 + 6 * k
    hh = 0.5 * h
    h6 = h / 6.0
    for sub in range(substeps):
        status, arm, a10, a11 = closed_chain_accel(arms, m_o, g, frj, fro, x0, x1, v0, v1, tau, buf,
                                                   base if sub == 0 else -1)
        if status != IK_OK:
            return status, arm
        if sub == 0:
            contact_forces_into(k, a10, a11, buf, base, 4)
        k2v0, k2v1 = v0 + hh * a10, v1 + hh * a11
        status, arm, a20, a21 = closed_chain_accel(arms, m_o, g, frj, fro, x0 + hh * v0, x1 + hh * v1,
                                                   k2v0, k2v1, tau, buf, -1)
        if status != IK_OK:
            return status, arm
        k3v0, k3v1 = v0 + hh * a20, v1 + hh * a21
        status, arm, a30, a31 = closed_chain_accel(arms, m_o, g, frj, fro, x0 + hh * k2v0, x1 + hh * k2v1,
                                                   k3v0, k3v1, tau, buf, -1)
        if status != IK_OK:
            return status, arm
        k4v0, k4v1 = v0 + h * a30, v1 + h * a31
        status, arm, a40, a41 = closed_chain_accel(arms, m_o, g, frj, fro, x0 + h * k3v0, x1 + h * k3v1,
                                                   k4v0, k4v1, tau, buf, -1)
        if status != IK_OK:
            return status, arm
        nx0 = x0 + h6 * (v0 + 2.0 * k2v0 + 2.0 * k3v0 + k4v0)
        nx1 = x1 + h6 * (v1 + 2.0 * k2v1 + 2.0 * k3v1 + k4v1)
        v0 = v0 + h6 * (a10 + 2.0 * a20 + 2.0 * a30 + a40)
        v1 = v1 + h6 * (a11 + 2.0 * a21 + 2.0 * a31 + a41)
        x0, x1 = nx0, nx1
    buf[0] = x0
    buf[1] = x1
    buf[2] = v0
    buf[3] = v1
    status, arm = joint_state_into(arms, x0, x1, v0, v1, buf, 4 + 2 * k)
    return status, -1


@inline
def joint_state_into(arms, x0, x1, v0, v1, buf, at):
    """(q1, q2, dq1, dq2) of arm i into buf[at + 4 i:at + 4 i + 4] (eq. 11); returns (status, arm)."""
    for i in range(len(arms)):
        ikc, dyn, rx, ry = arm_row(arms, i)
        status, q1, q2 = arm_ik(ikc, x0 + rx, x1 + ry)
        if status != IK_OK:
            return status, i
        q12 = q1 + q2
        dq1, dq2 = arm_joint_rates(ikc[2], ikc[3], math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12),
                                   v0, v1)
        j = at + 4 * i
        buf[j] = q1
        buf[j + 1] = q2
        buf[j + 2] = dq1
        buf[j + 3] = dq2
    return IK_OK, -1


@kernel
def closed_chain_joint_state(arms, x0, x1, v0, v1, buf, at):
    """:func:`joint_state_into` as an entry point (:meth:`~dualarm_sim.model.chain.MultiArmSystem.joint_state`)."""
    return joint_state_into(arms, x0, x1, v0, v1, buf, at)


@kernel
def closed_chain_object_terms(arms, g, frj, qs, qds, buf):
    """Each arm's :func:`~dualarm_sim.model.arm.arm_object_terms` from its joint state, into
    buf[20 i:20 i + 20]; ``qs`` and ``qds`` hold (q1, q2) and (dq1, dq2) per arm. Returns
    the first singular arm (|det J| below min_sin_elbow l1 l2, or NaN), or -1."""
    for i in range(len(arms)):
        ikc, dyn, rx, ry = arm_row(arms, i)
        q1, q2 = qs[i]
        dq1, dq2 = qds[i]
        q12 = q1 + q2
        T = arm_object_terms(dyn, math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), math.cos(q12),
                             math.sin(q12), dq1, dq2, g, frj)
        det, det_min = T[19], ikc[8] * ikc[2] * ikc[3]  # min_sin_elbow l1 l2, as PlanarArm._det_min
        if not (det >= det_min or det <= -det_min):
            return i
        for j in range(20):
            buf[20 * i + j] = T[j]
    return -1
