"""The fuzzy adaptive sliding-mode controller's arithmetic (eqs. 15-25) on flat buffers.

One source for two callers: :meth:`~dualarm_sim.control.controllers.FuzzySlidingModeController.update`
(the object the ROS controller node and the generic offline loop call) runs
:func:`fsmc_step` as Python on lists, and the compiled closed loop
(:mod:`dualarm_sim.simulation.closed_loop`) runs it compiled inside its kernel on numpy arrays
(:func:`~dualarm_sim.jit.inline`). Everything is indexed ``a[i][j]``, which a list of
lists, a list of tuples and a 2-D array all answer.

Buffers (k arms, m fuzzy sets, d = max(wrench_delay_steps, 1)):

- ``T``: the controller model's per-arm object terms, k rows of 20
  (:func:`~dualarm_sim.model.arm.arm_object_terms`), indexed by the names of their layout in
  :mod:`dualarm_sim.model.chain` (``Ti[M11]``, ``Ti[JI_A]``, ...);
- ``F_e``: the measured wrench, k rows of (F_x, F_y) (N);
- state: ``theta`` (2, m) fuzzy weights (eq. 18-20), ``d_hat`` (2k) internal-force model
  error, ``load_hat`` (2) the load observer's estimate (N), ``pred_ring`` (d, 2k + 1) the
  internal force predicted for the last d commands and ``obs_ring`` (d, 6) their drive
  (S0, S1, M11, M12, M22) for the load observer, the last column of each ring 1.0 where
  a slot holds a value, and ``counts`` (2) how many were written to each ring;
- outputs: ``s``, ``e``, ``F_hat``, ``tau_a`` (2 each), ``e_FI`` (2k), ``tau`` (2k, the
  joint torques per arm, flat); ``work`` (4, 2k) is scratch.

The string options travel as the float codes of :func:`step_params`.
"""

from __future__ import annotations

import math

from dualarm_sim.control.fuzzy import adapt_weights, fuzzy_basis_into, fuzzy_estimate
from dualarm_sim.jit import inline
from dualarm_sim.model.chain import (CT11, CT12, CT21, CT22, FT1, FT2, GT1, GT2, J11, J12, J21, J22, JI_A, JI_B, JI_C,
                                     JI_D, M11, M12, M22)
from dualarm_sim.model.chain_kernels import internal_force_into

FUZZY_INPUTS = ("velocity", "position", "error")
SWITCHING = ("sign", "saturation")
INTERNAL_FORCE = ("paper", "instantaneous", "feedforward")
PAPER, INSTANTANEOUS, FEEDFORWARD = 0.0, 1.0, 2.0  # INTERNAL_FORCE's codes


def step_params(p, m_o: float, g: float) -> tuple:
    """The step's parameters: a tuple of floats from ControllerParams ``p`` and the model's
    object mass m_o (kg) and gravity g (m/s^2); string options as their index in
    :data:`FUZZY_INPUTS`, :data:`SWITCHING` and :data:`INTERNAL_FORCE`."""
    return tuple(float(v) for v in (
        p.lambda_, p.k_d, p.w, p.K_I, p.gamma, FUZZY_INPUTS.index(p.fuzzy_input), p.fuzzy_width,
        p.adapt, p.adapt_gate, p.fuzzy, SWITCHING.index(p.switching), p.boundary_layer,
        p.torque_limit, INTERNAL_FORCE.index(p.internal_force), p.disturbance_filter,
        p.load_observer, m_o, g))


@inline
def tracking_errors(x, xd, r_x, r_xd, r_xdd, lam):
    """x_e, s, xdot_r, xddot_r of eqs. (15)-(16), flat:
    ``(e0, e1, s0, s1, v_r0, v_r1, a_r0, a_r1)``."""
    e0, e1 = x[0] - r_x[0], x[1] - r_x[1]
    ed0, ed1 = xd[0] - r_xd[0], xd[1] - r_xd[1]
    return (e0, e1, ed0 + lam * e0, ed1 + lam * e1,
            r_xd[0] - lam * e0, r_xd[1] - lam * e1, r_xdd[0] - lam * ed0, r_xdd[1] - lam * ed1)


@inline
def closed_chain(T, k, m_o, g):
    """D_a, C_a, G_a of eq. (14) from the per-arm terms, flat:
    ``(D11, D12, D22, C11, C12, C21, C22, G1, G2)``."""
    A11, A12, A22 = m_o, 0.0, m_o
    C11 = C12 = C21 = C22 = 0.0
    G1, G2 = 0.0, m_o * g
    for Ti in T:
        A11 += Ti[M11]
        A12 += Ti[M12]
        A22 += Ti[M22]
        C11 += Ti[CT11]
        C12 += Ti[CT12]
        C21 += Ti[CT21]
        C22 += Ti[CT22]
        G1 += Ti[GT1]
        G2 += Ti[GT2]
    return A11, A12, A22, C11, C12, C21, C22, G1, G2


@inline
def switch(s, switching, phi):
    """sgn(s) as printed in (17) (``switching`` 0.0), or the boundary layer sat(s / phi)."""
    if switching == 0.0:
        return 1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0
    v = s / phi
    return 1.0 if v > 1.0 else -1.0 if v < -1.0 else v


@inline
def torques_into(T, k, ta0, ta1, F_fr, limit, tau):
    """tau_i = J_i^T ((J_o^T)^+ tau_a + F_fr_i) of eq. (25) into ``tau`` (flat 2k), each
    component clipped to +-``limit`` when it is > 0; returns whether any was."""
    ua0, ua1 = ta0 / k, ta1 / k
    sat = False
    i = 0
    for Ti in T:
        f0, f1 = ua0 + F_fr[i], ua1 + F_fr[i + 1]
        t0 = Ti[J11] * f0 + Ti[J21] * f1
        t1 = Ti[J12] * f0 + Ti[J22] * f1
        if limit > 0.0:
            if abs(t0) > limit:
                t0, sat = math.copysign(limit, t0), True
            if abs(t1) > limit:
                t1, sat = math.copysign(limit, t1), True
        tau[i] = t0
        tau[i + 1] = t1
        i += 2
    return sat


@inline
def predict_internal(T, k, Da, v0, v1, tau, Fh0, Fh1, F):
    """Internal force the model predicts for joint torques ``tau`` (flat 2k) now, into ``F``
    (flat 2k; eqs. 1, 7, 14). ``Da`` is :func:`closed_chain`'s tuple, (Fh0, Fh1) every
    uncertainty estimate the law compensates."""
    D11, D12, D22, C11, C12, C21, C22, G1, G2 = Da
    r0 = -C11 * v0 - C12 * v1 - G1 - Fh0
    r1 = -C21 * v0 - C22 * v1 - G2 - Fh1
    i = 0
    for Ti in T:  # J_i^-T tau_i for now; the forces below
        t0, t1 = tau[i], tau[i + 1]
        u0 = Ti[JI_A] * t0 + Ti[JI_C] * t1
        u1 = Ti[JI_B] * t0 + Ti[JI_D] * t1
        F[i] = u0
        F[i + 1] = u1
        r0 += u0
        r1 += u1
        i += 2
    det = D11 * D22 - D12 * D12
    a0 = (D22 * r0 - D12 * r1) / det
    a1 = (D11 * r1 - D12 * r0) / det
    sx = sy = 0.0
    i = 0
    for Ti in T:
        f0 = F[i] - (Ti[CT11] * v0 + Ti[CT12] * v1 + Ti[GT1]) - (Ti[M11] * a0 + Ti[M12] * a1)
        f1 = F[i + 1] - (Ti[CT21] * v0 + Ti[CT22] * v1 + Ti[GT2]) - (Ti[M12] * a0 + Ti[M22] * a1)
        F[i] = f0
        F[i + 1] = f1
        sx += f0
        sy += f1
        i += 2
    sx /= k
    sy /= k
    for i in range(0, 2 * k, 2):
        F[i] -= sx
        F[i + 1] -= sy


@inline
def drive(T, k, v0, v1, tau, row):
    """The arms' drive on the object, for the load observer, into row[0:5]:
    (S0, S1, M11, M12, M22).

    Per arm, in object coordinates (eqs. 1, 11, 14), M_i xddot + b_i = J_i^-T tau_i - F_e,i
    with b_i = Ct_i xdot + gt_i + ft_i. Summed: M xddot = S - sum F_e, with
    S = sum (J_i^-T tau_i - b_i) and M = sum M_i.
    """
    S0 = S1 = D11 = D12 = D22 = 0.0  # D: the sum of the M_i
    i = 0
    for Ti in T:
        t0, t1 = tau[i], tau[i + 1]
        i += 2
        S0 += Ti[JI_A] * t0 + Ti[JI_C] * t1 - (Ti[CT11] * v0 + Ti[CT12] * v1 + Ti[GT1] + Ti[FT1])
        S1 += Ti[JI_B] * t0 + Ti[JI_D] * t1 - (Ti[CT21] * v0 + Ti[CT22] * v1 + Ti[GT2] + Ti[FT2])
        D11 += Ti[M11]
        D12 += Ti[M12]
        D22 += Ti[M22]
    row[0] = S0
    row[1] = S1
    row[2] = D11
    row[3] = D12
    row[4] = D22


@inline
def observe_load(row, F0, F1, beta, m, g, L):
    """Wrench-based load observer (ours, beyond the paper): update ``L`` (load_hat, N).

    The object obeys m xddot + m g e_y + f = sum F_e (eq. 14's object part), so with
    xddot = M^-1 (S - sum F_e) from the arms' model (``row``: :func:`drive`, recorded when
    the wrench sample's torque was commanded) and (F0, F1) = sum F_e measured, the load the
    model leaves out is

        Delta = sum F_e - m_model (xddot + g e_y) = (m - m_model)(xddot + g e_y) + f,

    filtered as Delta_hat += beta (Delta - Delta_hat). It enters the position law (17)
    beside F_hat. Exact arm models are assumed (the paper's premise); joint friction
    the model lacks biases xddot and so Delta.
    """
    if row[5] == 0.0:  # no drive recorded for that wrench sample
        return
    S0, S1, D11, D12, D22 = row[0], row[1], row[2], row[3], row[4]
    r0, r1 = S0 - F0, S1 - F1
    det = D11 * D22 - D12 * D12
    a0 = (D22 * r0 - D12 * r1) / det
    a1 = (D11 * r1 - D12 * r0) / det
    L[0] += beta * (F0 - m * a0 - L[0])
    L[1] += beta * (F1 - m * (a1 + g) - L[1])


@inline
def fsmc_step(P, centers, T, k, x, xd, F_e, r_x, r_xd, r_xdd, F_Id, dt, bufs):
    """One control period of the fuzzy adaptive sliding-mode controller; returns whether
    the torque limit clipped a component.

    Eqs. (15)-(20) for the position part and (23)-(25) for the internal force (see
    :mod:`dualarm_sim.control.controllers` for the three ``internal_force`` laws). ``x``, ``xd``:
    the measured object position (m) and velocity (m/s); ``r_x``, ``r_xd``, ``r_xdd``,
    ``F_Id``: the reference at the state's time; ``P``: :func:`step_params`; ``bufs``
    the tuple ``(theta, zeta, d_hat, load_hat, pred_ring, obs_ring, counts, s, e, F_hat,
    tau_a, e_FI, work, tau)`` of the buffers in the module docstring (one argument: a
    Python call passes it for less than the fourteen). The torques go to ``tau``.
    """
    (theta, zeta, d_hat, load_hat, pred_ring, obs_ring, counts, s_out, e_out, F_hat, tau_a, e_FI,
     work, tau) = bufs
    (lam, k_d, w, K, gamma, fuzzy_input, width, adapt, gate, fuzzy, switching, phi, limit,
     law, alpha, beta, m_o, g) = P
    n2 = 2 * k
    e0, e1, s0, s1, vr0, vr1, ar0, ar1 = tracking_errors(x, xd, r_x, r_xd, r_xdd, lam)
    Da = closed_chain(T, k, m_o, g)
    D11, D12, D22, C11, C12, C21, C22, G1, G2 = Da

    # Fuzzy estimate (19)-(20) of the lumped uncertainty, one system per axis.
    if fuzzy_input == 0.0:
        u0, u1 = xd[0], xd[1]
    elif fuzzy_input == 1.0:
        u0, u1 = x[0], x[1]
    else:
        u0, u1 = e0, e1
    zeta0, zeta1 = zeta[0], zeta[1]
    fuzzy_basis_into(u0, centers, width, zeta0)
    fuzzy_basis_into(u1, centers, width, zeta1)
    if fuzzy != 0.0:
        Fh0 = fuzzy_estimate(theta[0], zeta0)
        Fh1 = fuzzy_estimate(theta[1], zeta1)
    else:
        Fh0 = Fh1 = 0.0
    F_hat[0] = Fh0
    F_hat[1] = Fh1

    # Load observer (ours): the unmodelled load, from the wrench, beside F_hat. The
    # rings' oldest slot (that of the wrench sample) is the one this tick overwrites.
    F_I_meas, F_fr, F_Im, tau_share = work[0], work[1], work[2], work[3]
    F_o0, F_o1 = internal_force_into(F_e, k, F_I_meas)  # eq. (7), for (23) below
    nd = len(obs_ring)
    obs_row = obs_ring[int(counts[1]) % nd]
    if beta > 0.0:
        observe_load(obs_row, F_o0, F_o1, beta, m_o, g, load_hat)
        Fh0 += load_hat[0]
        Fh1 += load_hat[1]

    # Position law (17).
    s_out[0] = s0
    s_out[1] = s1
    e_out[0] = e0
    e_out[1] = e1
    ta0 = (D11 * ar0 + D12 * ar1 + C11 * vr0 + C12 * vr1 + G1
           + Fh0 - k_d * s0 - w * switch(s0, switching, phi))
    ta1 = (D12 * ar0 + D22 * ar1 + C21 * vr0 + C22 * vr1 + G2
           + Fh1 - k_d * s1 - w * switch(s1, switching, phi))
    tau_a[0] = ta0
    tau_a[1] = ta1

    # Adaptive law (18).
    if fuzzy != 0.0 and adapt != 0.0:
        if gate == 0.0 or abs(s0) <= gate:
            adapt_weights(theta[0], zeta0, s0, gamma, dt)
        if gate == 0.0 or abs(s1) <= gate:
            adapt_weights(theta[1], zeta1, s1, gamma, dt)

    # Internal force (23)-(25), one pass over the 2k components per law.
    if law == PAPER:
        for i in range(n2):
            e_i = F_I_meas[i] - F_Id[i]
            e_FI[i] = e_i
            F_fr[i] = F_Id[i] - K * e_i
    else:
        # Motion-induced internal force for the common part (J_o^T)^+ tau_a alone.
        f0, f1 = ta0 / k, ta1 / k
        i = 0
        for Ti in T:
            tau_share[i] = Ti[J11] * f0 + Ti[J21] * f1
            tau_share[i + 1] = Ti[J12] * f0 + Ti[J22] * f1
            i += 2
        predict_internal(T, k, Da, xd[0], xd[1], tau_share, Fh0, Fh1, F_Im)
        # Model error d: the measured wrench minus what the model predicted for it when
        # that torque was commanded (the sample is wrench_delay_steps old).
        pred_row = pred_ring[int(counts[0]) % nd]  # the oldest prediction; this tick's replaces it
        known = pred_row[n2] != 0.0
        g_K = K / (1.0 + K)
        for i in range(n2):
            F_m, F_d, F_Im_i = F_I_meas[i], F_Id[i], F_Im[i]
            e_FI[i] = F_m - F_d
            d_i = d_hat[i]
            if known:
                d_i = d_i + alpha * (F_m - pred_row[i] - d_i)
                d_hat[i] = d_i
            F_fr_i = F_d - g_K * (F_Im_i + d_i) if law == INSTANTANEOUS else F_d - F_Im_i - g_K * d_i
            F_fr[i] = F_fr_i
            F_Im[i] = F_Im_i + F_fr_i  # the prediction F_fr + F_Im, unless saturated (below)

    sat = torques_into(T, k, ta0, ta1, F_fr, limit, tau)
    if law != PAPER:
        if sat:
            predict_internal(T, k, Da, xd[0], xd[1], tau, Fh0, Fh1, pred_row)
        else:
            for i in range(n2):
                pred_row[i] = F_Im[i]
        pred_row[n2] = 1.0
        counts[0] += 1.0
    if beta > 0.0:
        drive(T, k, xd[0], xd[1], tau, obs_row)
        obs_row[5] = 1.0
    else:
        obs_row[5] = 0.0
    counts[1] += 1.0
    return sat
