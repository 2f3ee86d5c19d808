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
    mass_hat: float = 0.0                          # baseline: object-mass estimate
    ticks: int = 0

    def reset(self, n_axes: int, n_sets: int, theta0: float, k: int, delay: int,
              mass0: float = 0.0) -> None:
        self.theta = [[theta0] * n_sets for _ in range(n_axes)]
        self.pred_hist = deque([None] * max(delay, 1), maxlen=max(delay, 1))
        self.d_hat = [0.0] * (2 * k)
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
    def controller_model(sc: Scenario, model_object_mass: float = 0.0) -> MultiArmSystem:
        """The controller's model: the arms as known, friction unknown, its own object mass."""
        m = model_object_mass if model_object_mass > 0.0 else sc.object.mass
        return MultiArmSystem(sc.arms, sc.object.replace(mass=m),
                              FrictionParams(viscous=0.0, coulomb=0.0), sc.sim.min_sin_elbow,
                              sc.reference.center)

    def _errors(self, meas: Measurement, ref: ReferenceSample, lam: float):
        """x_e, s, xdot_r, xddot_r of eqs. (15)-(16), per axis."""
        e0, e1 = meas.x[0] - ref.x[0], meas.x[1] - ref.x[1]
        ed0, ed1 = meas.xd[0] - ref.xd[0], meas.xd[1] - ref.xd[1]
        return ((e0, e1), (ed0 + lam * e0, ed1 + lam * e1),
                (ref.xd[0] - lam * e0, ref.xd[1] - lam * e1),
                (ref.xdd[0] - lam * ed0, ref.xdd[1] - lam * ed1))

    @staticmethod
    def _closed_chain(terms, m_o: float, g: float):
        """D_a, C_a, G_a of eq. (14) from the per-arm terms, as flat floats."""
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
        return (A11, A12, A22), (C11, C12, C21, C22), (G1, G2)

    def _torques(self, terms, tau_a, F_fr, limit: float):
        """tau_i = J_i^T ((J_o^T)^+ tau_a + F_fr_i) of eq. (25), with an optional limit."""
        k = self.k
        ua0, ua1 = tau_a[0] / k, tau_a[1] / k
        taus = []
        sat = False
        for i, T in enumerate(terms):
            f0, f1 = ua0 + F_fr[2 * i], ua1 + F_fr[2 * i + 1]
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

    def _predict_internal(self, terms, D, C, G, xd, tau, F_hat):
        """Internal force (flat 2k) the model predicts for joint torques ``tau`` now (eqs. 1, 7, 14)."""
        r0 = -C[0] * xd[0] - C[1] * xd[1] - G[0] - F_hat[0]
        r1 = -C[2] * xd[0] - C[3] * xd[1] - G[1] - F_hat[1]
        for T, (t0, t1) in zip(terms, tau):
            r0 += T[4] * t0 + T[6] * t1
            r1 += T[5] * t0 + T[7] * t1
        det = D[0] * D[2] - D[1] * D[1]
        a0 = (D[2] * r0 - D[1] * r1) / det
        a1 = (D[0] * r1 - D[1] * r0) / det
        F = []
        sx = sy = 0.0
        for T, (t0, t1) in zip(terms, tau):
            f0 = (T[4] * t0 + T[6] * t1) - (T[11] * xd[0] + T[12] * xd[1] + T[15]) - (T[8] * a0 + T[9] * a1)
            f1 = (T[5] * t0 + T[7] * t1) - (T[13] * xd[0] + T[14] * xd[1] + T[16]) - (T[9] * a0 + T[10] * a1)
            F.append(f0)
            F.append(f1)
            sx += f0
            sy += f1
        k = self.k
        sx /= k
        sy /= k
        for i in range(k):
            F[2 * i] -= sx
            F[2 * i + 1] -= sy
        return F

    @staticmethod
    def _measured_internal(F_e):
        k = len(F_e)
        mx = sum(f[0] for f in F_e) / k
        my = sum(f[1] for f in F_e) / k
        out = []
        for f in F_e:
            out.append(f[0] - mx)
            out.append(f[1] - my)
        return out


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
    def from_scenario(cls, sc: Scenario) -> "FuzzySlidingModeController":
        return cls(sc.controller, cls.controller_model(sc, sc.controller.model_object_mass),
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
        model = self.model
        lam = p.lambda_
        e, s, v_r, a_r = self._errors(meas, ref, lam)
        terms = model.terms_from_joints(meas.q, meas.qd)
        D, C, G = self._closed_chain(terms, model.m_o, model.g)

        # Fuzzy estimate (19)-(20) of the lumped uncertainty, one system per axis.
        out = self.out
        zetas = []
        for j in range(2):
            u = meas.xd[j] if p.fuzzy_input == "velocity" else (
                meas.x[j] if p.fuzzy_input == "position" else e[j])
            zeta = fuzzy_basis(u, p.fuzzy_centers, p.fuzzy_width)
            zetas.append(zeta)
            out.F_hat[j] = fuzzy_estimate(st.theta[j], zeta) if p.fuzzy else 0.0
        F_hat = out.F_hat

        # Position law (17).
        tau_a = out.tau_a
        out.s[0], out.s[1] = s
        out.e[0], out.e[1] = e
        sw0 = _switch(s[0], p)
        sw1 = _switch(s[1], p)
        tau_a[0] = (D[0] * a_r[0] + D[1] * a_r[1] + C[0] * v_r[0] + C[1] * v_r[1] + G[0]
                    + F_hat[0] - p.k_d * s[0] - p.w * sw0)
        tau_a[1] = (D[1] * a_r[0] + D[2] * a_r[1] + C[2] * v_r[0] + C[3] * v_r[1] + G[1]
                    + F_hat[1] - p.k_d * s[1] - p.w * sw1)

        # Adaptive law (18).
        if p.fuzzy and p.adapt:
            gate = p.adapt_gate
            for j in range(2):
                if gate == 0.0 or abs(s[j]) <= gate:
                    adapt_weights(st.theta[j], zetas[j], s[j], p.gamma, dt)

        # Internal force (23)-(25).
        F_Id = ref.F_Id
        F_I_meas = self._measured_internal(meas.F_e)
        e_FI = out.e_FI
        for i in range(2 * self.k):
            e_FI[i] = F_I_meas[i] - F_Id[i]
        K = p.K_I
        if p.internal_force == "paper":
            F_fr = [F_Id[i] - K * e_FI[i] for i in range(2 * self.k)]
        else:
            # Model error: the measured wrench minus what the model predicted for it when
            # that torque was commanded (the sample is wrench_delay_steps old).
            pred_old = st.pred_hist[0]
            d = st.d_hat
            if pred_old is not None:
                alpha = p.disturbance_filter
                for i in range(2 * self.k):
                    d[i] += alpha * (F_I_meas[i] - pred_old[i] - d[i])
            # Motion-induced internal force for the common part (J_o^T)^+ tau_a alone.
            k = self.k
            share = [(tau_a[0] / k, tau_a[1] / k)] * k
            tau_share = [(T[0] * f0 + T[2] * f1, T[1] * f0 + T[3] * f1) for T, (f0, f1) in zip(terms, share)]
            F_Im = self._predict_internal(terms, D, C, G, meas.xd, tau_share, F_hat)
            g = K / (1.0 + K)
            if p.internal_force == "instantaneous":
                F_fr = [F_Id[i] - g * (F_Im[i] + d[i]) for i in range(2 * k)]
            else:
                F_fr = [F_Id[i] - F_Im[i] - g * d[i] for i in range(2 * k)]

        taus = self._torques(terms, tau_a, F_fr, p.torque_limit)
        if p.internal_force != "paper":
            if out.saturated:
                pred_new = self._predict_internal(terms, D, C, G, meas.xd, taus, F_hat)
            else:
                pred_new = [F_fr[i] + F_Im[i] for i in range(2 * self.k)]
            st.pred_hist.append(pred_new)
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
    def from_scenario(cls, sc: Scenario) -> "AdaptivePositionController":
        return cls(sc.baseline, cls.controller_model(sc, sc.controller.model_object_mass),
                   sc.sim.wrench_delay_steps)

    def reset(self) -> None:
        m0 = self.params.mass0 if self.params.mass0 > 0.0 else self.model.m_o
        self.state.reset(2, 0, 0.0, self.k, self.wrench_delay_steps, mass0=m0)

    def update(self, t: float, dt: float, meas: Measurement, ref: ReferenceSample):
        p = self.params
        st = self.state
        model = self.model
        e, s, v_r, a_r = self._errors(meas, ref, p.lambda_)
        terms = model.terms_from_joints(meas.q, meas.qd)
        # Arms-only closed chain: the object's share enters through m_hat.
        D, C, G = self._closed_chain(terms, 0.0, model.g)
        Y0, Y1 = a_r[0], a_r[1] + model.g
        m = st.mass_hat
        out = self.out
        out.tau_a[0] = m * Y0 + D[0] * a_r[0] + D[1] * a_r[1] + C[0] * v_r[0] + C[1] * v_r[1] + G[0] - p.k_d * s[0]
        out.tau_a[1] = m * Y1 + D[1] * a_r[0] + D[2] * a_r[1] + C[2] * v_r[0] + C[3] * v_r[1] + G[1] - p.k_d * s[1]
        st.mass_hat = m - dt * p.gamma_mass * (s[0] * Y0 + s[1] * Y1)
        out.s[0], out.s[1] = s
        out.e[0], out.e[1] = e
        F_I_meas = self._measured_internal(meas.F_e)
        for i in range(2 * self.k):
            out.e_FI[i] = F_I_meas[i] - ref.F_Id[i]
        taus = self._torques(terms, out.tau_a, ref.F_Id, 0.0)
        st.ticks += 1
        return taus


def make_controller(sc: Scenario):
    """The controller a scenario asks for (``method``)."""
    if sc.method == "baseline":
        return AdaptivePositionController.from_scenario(sc)
    return FuzzySlidingModeController.from_scenario(sc)
