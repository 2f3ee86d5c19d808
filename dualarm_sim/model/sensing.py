"""What the controller can measure: the object state from the joint encoders.

A real cell measures joint angles and rates, not the object. With rigid grasps every arm
sees the object: x = FK_i(q_i) - r_OG_i and xdot = J_i(q_i) qdot_i (eqs. 8-10). We
average over the arms. The ROS controller node measures the object this way; the offline
simulator hands the controller the true object state, which agrees to rounding (about
1e-16 m), and the sim-clock test shows the graph and the offline run agree to 1e-16 m.
"""

from __future__ import annotations


def object_state_from_joints(model, qs, qds):
    """Object position (m) and velocity (m/s) from every arm's joint state, averaged.

    Parameters
    ----------
    model : MultiArmSystem
        Supplies each arm's geometry (base, links, grasp offset).
    qs, qds : sequence of k pairs
        Joint angles (rad) and rates (rad/s).

    Returns
    -------
    x, xd : (float, float)
    """
    sx = sy = svx = svy = 0.0
    for arm, (q1, q2), (dq1, dq2) in zip(model.arms, qs, qds):
        t = arm.terms(q1, q2, 0.0, 0.0, 0.0)
        px, py = arm.fk(q1, q2)
        sx += px - arm.rx
        sy += py - arm.ry
        svx += t[9] * dq1 + t[10] * dq2
        svy += t[11] * dq1 + t[12] * dq2
    k = model.k
    return (sx / k, sy / k), (svx / k, svy / k)
