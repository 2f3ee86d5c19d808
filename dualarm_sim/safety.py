"""Safe behaviour when commands stop, and workspace checks of whole trajectories."""

from __future__ import annotations

import math

from .errors import WorkspaceError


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
        G1, G2, J11, J12, J21, J22 = t[7], t[8], t[9], t[10], t[11], t[12]
        out.append((G1 + J21 * share - damping * dq1, G2 + J22 * share - damping * dq2))
    return out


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
