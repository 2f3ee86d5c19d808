"""The fuzzy adaptive robust sliding-mode force/position controller (eqs. 15-25),
and the comparison method (adaptive position control without friction compensation).

Both controllers follow the ros2_controllers convention: ``update(t, dt, meas, ref)``
receives the time and the period, never reads a clock, and keeps its memory in an
explicit state object with ``reset()``. The same object runs in the offline simulator
and in the ROS controller node.

Internal force and the one-period-old wrench
--------------------------------------------
With a rigid grasp the internal force is an algebraic function of the torque applied
now: with tau = J_e^T ((J_o^T)^+ tau_a + F_fr) (eq. 25),

    F_I(k) = F_fr(k) + F_Im(k),

where F_Im = P(-b - M xddot) is the motion-induced internal force (P the projector onto
the null space of J_o^T; b, M the arms' object-space bias and inertia). An F/T sensor
reports the wrench of the previous period, so the printed law (23),
F_fr(k) = F_Id - K_I (F_I(k-1) - F_Id), gives

    e(k) = -K_I e(k-1) + F_Im(k) - ...,

stable only for 0 <= K_I < 1 (with a delay of d periods the poles are K_I^(1/d), the same
bound). Steady error for slowly varying F_Im: F_Im / (1 + K_I). ``internal_force="paper"``
keeps that law; with K_I = 5 it diverges within milliseconds and the simulator reports
it. ``"instantaneous"`` applies (23) to the *current* internal force, predicted from the
model with the torque about to be applied and corrected by the measured model error
d(k) = F_I_meas - F_I_pred, where F_I_pred is what the model predicted, at the tick the
wrench was sampled, for the torque applied then. Solving the algebraic loop gives
F_fr = F_Id - K_I / (1 + K_I) (F_Im_hat + d): stable for every K_I >= 0, error
F_Im / (1 + K_I). ``"feedforward"`` also cancels the predicted F_Im:
F_fr = F_Id - F_Im_hat - K_I / (1 + K_I) d, error (model error) / (1 + K_I).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from .fuzzy import adapt_weights, fuzzy_basis, fuzzy_estimate
from .model import MultiArmSystem
from .params import BaselineParams, ControllerParams, FrictionParams, Scenario


@dataclass
class Measurement:
    """What the controller sees at one tick.

    Attributes
    ----------
    t : float
        Time the state was measured (s).
    x, xd : sequence of 2 floats
        Object position p_WO (m) and velocity (m/s), world frame.
    q, qd : sequence of k pairs
        Joint angles (rad) and rates (rad/s), per arm.
    F_e : sequence of k pairs
        Force each end effector applies to the object (N, world frame), as the F/T
        sensor reports it (typically one period old).
    """

    t: float
    x: tuple
    xd: tuple
    q: list
    qd: list
    F_e: list


@dataclass
class ReferenceSample:
    """x_d, xdot_d, xddot_d (m, m/s, m/s^2) and F_Id (N, flat 2k) at one time."""

    x: tuple
    xd: tuple
    xdd: tuple
    F_Id: tuple


@dataclass
class ControllerOutput:
    """Diagnostics of the last update (no allocation beyond these fields)."""

    s: list = field(default_factory=lambda: [0.0, 0.0])
    e: list = field(default_factory=lambda: [0.0, 0.0])
    F_hat: list = field(default_factory=lambda: [0.0, 0.0])
    e_FI: list = field(default_factory=list)   # measured F_I - F_Id, flat 2k
    tau_a: list = field(default_factory=lambda: [0.0, 0.0])
    saturated: bool = False


@dataclass
class ControllerState:
    """Memory of the controller: adaptive weights, torque history, model-error estimate."""

    theta: list = field(default_factory=list)      # n lists of m weights (eq. 18-20)
    pred_hist: deque = field(default_factory=deque)  # predicted F_I of the last commands, newest last
    d_hat: list = field(default_factory=list)      # internal-force model error, flat 2k
    obs_hist: deque = field(default_factory=deque)   # (S, M) of the last commands, newest last
    load_hat: list = field(default_factory=lambda: [0.0, 0.0])  # load observer's estimate (N)
    mass_hat: float = 0.0                          # baseline: object-mass estimate
    ticks: int = 0

    def reset(self, n_axes: int, n_sets: int, theta0: float, k: int, delay: int,
              mass0: float = 0.0) -> None:
        self.theta = [[theta0] * n_sets for _ in range(n_axes)]
        self.pred_hist = deque([None] * max(delay, 1), maxlen=max(delay, 1))
        self.d_hat = [0.0] * (2 * k)
        self.obs_hist = deque([None] * max(delay, 1), maxlen=max(delay, 1))
        self.load_hat = [0.0, 0.0]
        self.mass_hat = mass0
        self.ticks = 0


class _ObjectSpaceController:
    """What both controllers share: errors (15-16), model terms (14), torque map (25)."""

    def __init__(self, model: MultiArmSystem, wrench_delay_steps: int = 1):
        self.model = model
        self.k = model.k
        self.wrench_delay_steps = wrench_delay_steps
        self.state = ControllerState()
        self.out = ControllerOutput(e_FI=[0.0] * (2 * self.k))
        self.reset()

    @staticmethod
    def controller_model(sc: Scenario, model_object_mass: float = 0.0,
                         compiled: bool | None = None) -> MultiArmSystem:
        """The controller's model: the arms as known, friction unknown, its own object mass.
        ``compiled`` as in :class:`~dualarm_sim.model.MultiArmSystem`."""
        m = model_object_mass if model_object_mass > 0.0 else sc.object.mass
        return MultiArmSystem(sc.arms, sc.object.replace(mass=m),
                              FrictionParams(viscous=0.0, coulomb=0.0), sc.sim.min_sin_elbow,
                              sc.reference.center, compiled)

    def _errors(self, meas: Measurement, ref: ReferenceSample, lam: float):
        """x_e, s, xdot_r, xddot_r of eqs. (15)-(16), flat:
        ``(e0, e1, s0, s1, v_r0, v_r1, a_r0, a_r1)``."""
        x, xd = meas.x, meas.xd
        r_x, r_xd, r_xdd = ref.x, ref.xd, ref.xdd
        e0, e1 = x[0] - r_x[0], x[1] - r_x[1]
        ed0, ed1 = xd[0] - r_xd[0], xd[1] - r_xd[1]
        return (e0, e1, ed0 + lam * e0, ed1 + lam * e1,
                r_xd[0] - lam * e0, r_xd[1] - lam * e1, r_xdd[0] - lam * ed0, r_xdd[1] - lam * ed1)

    @staticmethod
    def _closed_chain(terms, m_o: float, g: float):
        """D_a, C_a, G_a of eq. (14) from the per-arm terms, flat:
        ``(D11, D12, D22, C11, C12, C21, C22, G1, G2)``."""
        A11, A12, A22 = m_o, 0.0, m_o
        C11 = C12 = C21 = C22 = 0.0
        G1, G2 = 0.0, m_o * g
        for T in terms:
            A11 += T[8]
            A12 += T[9]
            A22 += T[10]
            C11 += T[11]
            C12 += T[12]
            C21 += T[13]
            C22 += T[14]
            G1 += T[15]
            G2 += T[16]
        return A11, A12, A22, C11, C12, C21, C22, G1, G2

    def _torques(self, terms, ta0, ta1, F_fr, limit: float):
        """tau_i = J_i^T ((J_o^T)^+ tau_a + F_fr_i) of eq. (25), with an optional limit."""
        k = self.k
        ua0, ua1 = ta0 / k, ta1 / k
        taus = []
        sat = False
        i = 0
        for T in terms:
            f0, f1 = ua0 + F_fr[i], ua1 + F_fr[i + 1]
            i += 2
            t0 = T[0] * f0 + T[2] * f1
            t1 = T[1] * f0 + T[3] * f1
            if limit > 0.0:
                if abs(t0) > limit:
                    t0, sat = math.copysign(limit, t0), True
                if abs(t1) > limit:
                    t1, sat = math.copysign(limit, t1), True
            taus.append((t0, t1))
        self.out.saturated = sat
        return taus

    def _predict_internal(self, terms, Da, xd, tau, F_hat):
        """Internal force (flat 2k) the model predicts for joint torques ``tau`` now (eqs. 1, 7, 14).

        ``Da`` is the flat closed chain of :meth:`_closed_chain`.
        """
        D11, D12, D22, C11, C12, C21, C22, G1, G2 = Da
        v0, v1 = xd[0], xd[1]
        r0 = -C11 * v0 - C12 * v1 - G1 - F_hat[0]
        r1 = -C21 * v0 - C22 * v1 - G2 - F_hat[1]
        F = []  # J_i^-T tau_i for now; the forces below
        for T, (t0, t1) in zip(terms, tau):
            u0 = T[4] * t0 + T[6] * t1
            u1 = T[5] * t0 + T[7] * t1
            F.append(u0)
            F.append(u1)
            r0 += u0
            r1 += u1
        det = D11 * D22 - D12 * D12
        a0 = (D22 * r0 - D12 * r1) / det
        a1 = (D11 * r1 - D12 * r0) / det
        sx = sy = 0.0
        i = 0
        for T in terms:
            f0 = F[i] - (T[11] * v0 + T[12] * v1 + T[15]) - (T[8] * a0 + T[9] * a1)
            f1 = F[i + 1] - (T[13] * v0 + T[14] * v1 + T[16]) - (T[9] * a0 + T[10] * a1)
            F[i] = f0
            F[i + 1] = f1
            i += 2
            sx += f0
            sy += f1
        k = self.k
        sx /= k
        sy /= k
        for i in range(0, 2 * k, 2):
            F[i] -= sx
            F[i + 1] -= sy
        return F

    def _drive(self, terms, xd, tau):
        """(S0, S1, M11, M12, M22): the arms' drive on the object, for the load observer.

        Per arm, in object coordinates (eqs. 1, 11, 14), M_i xddot + b_i = J_i^-T tau_i - F_e,i
        with b_i = Ct_i xdot + gt_i + ft_i. Summed: M xddot = S - sum F_e, with
        S = sum (J_i^-T tau_i - b_i) and M = sum M_i.
        """
        v0, v1 = xd[0], xd[1]
        S0 = S1 = M11 = M12 = M22 = 0.0
        for T, (t0, t1) in zip(terms, tau):
            S0 += T[4] * t0 + T[6] * t1 - (T[11] * v0 + T[12] * v1 + T[15] + T[17])
            S1 += T[5] * t0 + T[7] * t1 - (T[13] * v0 + T[14] * v1 + T[16] + T[18])
            M11 += T[8]
            M12 += T[9]
            M22 += T[10]
        return S0, S1, M11, M12, M22

    def _observe_load(self, F_e, beta: float) -> None:
        """Wrench-based load observer (ours, beyond the paper): update ``state.load_hat``.

        The object obeys m xddot + m g e_y + f = sum F_e (eq. 14's object part), so with
        xddot = M^-1 (S - sum F_e) from the arms' model (:meth:`_drive`, recorded when the
        wrench sample's torque was commanded), the load the model leaves out is

            Delta = sum F_e - m_model (xddot + g e_y) = (m - m_model)(xddot + g e_y) + f,

        filtered as Delta_hat += beta (Delta - Delta_hat). It enters the position law (17)
        beside F_hat. Exact arm models are assumed (the paper's premise); joint friction
        the model lacks biases xddot and so Delta.
        """
        st = self.state
        drive = st.obs_hist[0]
        if drive is None:
            return
        S0, S1, M11, M12, M22 = drive
        F0 = F1 = 0.0
        for f0, f1 in F_e:
            F0 += f0
            F1 += f1
        r0, r1 = S0 - F0, S1 - F1
        det = M11 * M22 - M12 * M12
        a0 = (M22 * r0 - M12 * r1) / det
        a1 = (M11 * r1 - M12 * r0) / det
        m = self.model.m_o
        L = st.load_hat
        L[0] += beta * (F0 - m * a0 - L[0])
        L[1] += beta * (F1 - m * (a1 + self.model.g) - L[1])

    # F_I of the measured wrench (eq. 7): the plant model's own function.
    _measured_internal = staticmethod(MultiArmSystem.internal_force)


class FuzzySlidingModeController(_ObjectSpaceController):
    """Fuzzy adaptive robust sliding-mode force/position control, Zhu et al. (2023).

    Parameters
    ----------
    params : ControllerParams
    model : MultiArmSystem
        The controller's model (arms known, friction unknown); see :meth:`from_scenario`.
    wrench_delay_steps : int
        Age, in periods, of the wrench in each measurement (for the model-error estimate).
    """

    def __init__(self, params: ControllerParams, model: MultiArmSystem, wrench_delay_steps: int = 1):
        self.params = params
        super().__init__(model, wrench_delay_steps)

    @classmethod
    def from_scenario(cls, sc: Scenario, compiled: bool | None = None) -> "FuzzySlidingModeController":
        return cls(sc.controller, cls.controller_model(sc, sc.controller.model_object_mass, compiled),
                   sc.sim.wrench_delay_steps)

    def reset(self) -> None:
        p = self.params
        self.state.reset(2, len(p.fuzzy_centers), p.theta0, self.k, self.wrench_delay_steps)

    def set_params(self, params: ControllerParams) -> None:
        """Change gains at run time; the adaptive weights are kept."""
        self.params = params

    def update(self, t: float, dt: float, meas: Measurement, ref: ReferenceSample):
        """One control period: returns the joint torques, a list of k (tau_1, tau_2) pairs.

        Implements eqs. (15)-(20) for the position part and (23)-(25) for the internal
        force; ``self.out`` holds the diagnostics, ``self.state`` the memory.
        """
        p = self.params
        st = self.state
        out = self.out
        model = self.model
        k = self.k
        n2 = 2 * k
        e0, e1, s0, s1, vr0, vr1, ar0, ar1 = self._errors(meas, ref, p.lambda_)
        terms = model.terms_from_joints(meas.q, meas.qd)
        Da = self._closed_chain(terms, model.m_o, model.g)
        D11, D12, D22, C11, C12, C21, C22, G1, G2 = Da

        # Fuzzy estimate (19)-(20) of the lumped uncertainty, one system per axis.
        F_hat = out.F_hat
        fuzzy_input = p.fuzzy_input
        if fuzzy_input == "velocity":
            u0, u1 = meas.xd[0], meas.xd[1]
        elif fuzzy_input == "position":
            u0, u1 = meas.x[0], meas.x[1]
        else:
            u0, u1 = e0, e1
        zeta0 = fuzzy_basis(u0, p.fuzzy_centers, p.fuzzy_width)
        zeta1 = fuzzy_basis(u1, p.fuzzy_centers, p.fuzzy_width)
        theta = st.theta
        if p.fuzzy:
            F_hat[0] = Fh0 = fuzzy_estimate(theta[0], zeta0)
            F_hat[1] = Fh1 = fuzzy_estimate(theta[1], zeta1)
        else:
            F_hat[0] = F_hat[1] = Fh0 = Fh1 = 0.0

        # Load observer (ours): the unmodelled load, from the wrench, beside F_hat.
        beta = p.load_observer
        if beta > 0.0:
            self._observe_load(meas.F_e, beta)
            L0, L1 = st.load_hat
            Fh0 += L0
            Fh1 += L1

        # Position law (17).
        out.s[0], out.s[1] = s0, s1
        out.e[0], out.e[1] = e0, e1
        k_d, w = p.k_d, p.w
        ta0 = (D11 * ar0 + D12 * ar1 + C11 * vr0 + C12 * vr1 + G1
               + Fh0 - k_d * s0 - w * _switch(s0, p))
        ta1 = (D12 * ar0 + D22 * ar1 + C21 * vr0 + C22 * vr1 + G2
               + Fh1 - k_d * s1 - w * _switch(s1, p))
        out.tau_a[0], out.tau_a[1] = ta0, ta1

        # Adaptive law (18).
        if p.fuzzy and p.adapt:
            gate = p.adapt_gate
            if gate == 0.0 or abs(s0) <= gate:
                adapt_weights(theta[0], zeta0, s0, p.gamma, dt)
            if gate == 0.0 or abs(s1) <= gate:
                adapt_weights(theta[1], zeta1, s1, p.gamma, dt)

        # Internal force (23)-(25), one pass over the 2k components per law.
        F_Id = ref.F_Id
        F_I_meas = self._measured_internal(meas.F_e)
        e_FI = out.e_FI
        K = p.K_I
        internal_force = p.internal_force
        F_fr = []
        if internal_force == "paper":
            for i in range(n2):
                e_FI[i] = e_i = F_I_meas[i] - F_Id[i]
                F_fr.append(F_Id[i] - K * e_i)
        else:
            # Motion-induced internal force for the common part (J_o^T)^+ tau_a alone.
            f0, f1 = ta0 / k, ta1 / k
            tau_share = []
            for T in terms:
                tau_share.append((T[0] * f0 + T[2] * f1, T[1] * f0 + T[3] * f1))
            F_all = (Fh0, Fh1)  # every uncertainty estimate the law compensates
            F_Im = self._predict_internal(terms, Da, meas.xd, tau_share, F_all)
            # Model error d: the measured wrench minus what the model predicted for it when
            # that torque was commanded (the sample is wrench_delay_steps old).
            pred_old = st.pred_hist[0]
            d = st.d_hat
            alpha = p.disturbance_filter
            g = K / (1.0 + K)
            instantaneous = internal_force == "instantaneous"
            for i in range(n2):
                F_m, F_d, F_Im_i = F_I_meas[i], F_Id[i], F_Im[i]
                e_FI[i] = F_m - F_d
                d_i = d[i]
                if pred_old is not None:
                    d[i] = d_i = d_i + alpha * (F_m - pred_old[i] - d_i)
                F_fr_i = F_d - g * (F_Im_i + d_i) if instantaneous else F_d - F_Im_i - g * d_i
                F_fr.append(F_fr_i)
                F_Im[i] = F_Im_i + F_fr_i  # the prediction F_fr + F_Im, unless saturated (below)

        taus = self._torques(terms, ta0, ta1, F_fr, p.torque_limit)
        if internal_force != "paper":
            st.pred_hist.append(self._predict_internal(terms, Da, meas.xd, taus, F_all)
                                if out.saturated else F_Im)
        st.obs_hist.append(self._drive(terms, meas.xd, taus) if beta > 0.0 else None)
        st.ticks += 1
        return taus


def _switch(s: float, p: ControllerParams) -> float:
    """sgn(s) as printed in (17), or the boundary layer sat(s / phi)."""
    if p.switching == "sign":
        return 1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0
    v = s / p.boundary_layer
    return 1.0 if v > 1.0 else -1.0 if v < -1.0 else v


class AdaptivePositionController(_ObjectSpaceController):
    """The comparison method: adaptive position control without friction compensation.

    The paper's ref. [29] is not specified beyond its name, so this is the classic
    Slotine-Li adaptive law on the uncertain object mass, in object coordinates:

        tau_a = m_hat (xddot_r + g e_y) + sum M_i xddot_r + C_a xdot_r + sum gt_i - k_d s,
        dm_hat/dt = -gamma s^T (xddot_r + g e_y),

    with no fuzzy estimate, no robust term and no friction model. The internal force is
    commanded open loop, F_fr = F_Id (no force feedback).
    """

    def __init__(self, params: BaselineParams, model: MultiArmSystem, wrench_delay_steps: int = 1):
        self.params = params
        super().__init__(model, wrench_delay_steps)

    @classmethod
    def from_scenario(cls, sc: Scenario, compiled: bool | None = None) -> "AdaptivePositionController":
        return cls(sc.baseline, cls.controller_model(sc, sc.controller.model_object_mass, compiled),
                   sc.sim.wrench_delay_steps)

    def reset(self) -> None:
        m0 = self.params.mass0 if self.params.mass0 > 0.0 else self.model.m_o
        self.state.reset(2, 0, 0.0, self.k, self.wrench_delay_steps, mass0=m0)

    def update(self, t: float, dt: float, meas: Measurement, ref: ReferenceSample):
        p = self.params
        st = self.state
        model = self.model
        e0, e1, s0, s1, vr0, vr1, ar0, ar1 = self._errors(meas, ref, p.lambda_)
        terms = model.terms_from_joints(meas.q, meas.qd)
        # Arms-only closed chain: the object's share enters through m_hat.
        D11, D12, D22, C11, C12, C21, C22, G1, G2 = self._closed_chain(terms, 0.0, model.g)
        Y0, Y1 = ar0, ar1 + model.g
        m = st.mass_hat
        out = self.out
        ta0 = m * Y0 + D11 * ar0 + D12 * ar1 + C11 * vr0 + C12 * vr1 + G1 - p.k_d * s0
        ta1 = m * Y1 + D12 * ar0 + D22 * ar1 + C21 * vr0 + C22 * vr1 + G2 - p.k_d * s1
        out.tau_a[0], out.tau_a[1] = ta0, ta1
        st.mass_hat = m - dt * p.gamma_mass * (s0 * Y0 + s1 * Y1)
        out.s[0], out.s[1] = s0, s1
        out.e[0], out.e[1] = e0, e1
        F_I_meas = self._measured_internal(meas.F_e)
        for i in range(2 * self.k):
            out.e_FI[i] = F_I_meas[i] - ref.F_Id[i]
        taus = self._torques(terms, ta0, ta1, ref.F_Id, 0.0)
        st.ticks += 1
        return taus


def make_controller(sc: Scenario, compiled: bool | None = None):
    """The controller a scenario asks for (``method``); ``compiled`` for its model's kernels."""
    if sc.method == "baseline":
        return AdaptivePositionController.from_scenario(sc, compiled)
    return FuzzySlidingModeController.from_scenario(sc, compiled)
