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

from dataclasses import dataclass, field

import numpy as np

from dualarm_sim import jit
from dualarm_sim.control.law import (closed_chain, fsmc_step, step_params, torques_into, tracking_errors)
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.model.chain_kernels import closed_chain_object_terms
from dualarm_sim.params.scenario import BaselineParams, ControllerParams, FrictionParams, Scenario
from dualarm_sim.control.signals import Measurement, ReferenceSample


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
    """Memory of the controller: adaptive weights, torque history, model-error estimate.

    The fuzzy controller's step (:func:`~dualarm_sim.control.law.fsmc_step`) updates these
    buffers in place (lists in Python, numpy arrays for a compiled step) and binds them
    once per :meth:`reset`: change their elements, replace them only through ``reset()``.
    """

    theta: list = field(default_factory=list)      # n lists of m weights (eq. 18-20)
    d_hat: list = field(default_factory=list)      # internal-force model error, flat 2k
    load_hat: list = field(default_factory=lambda: [0.0, 0.0])  # load observer's estimate (N)
    # The internal force predicted for the last d commands (2k, then 1.0 where set) and
    # their drive on the object (S0, S1, M11, M12, M22, then 1.0 where set), d slots each;
    # counts: how many were written to each (the oldest slot is count % d).
    pred_ring: list = field(default_factory=list)
    obs_ring: list = field(default_factory=list)
    counts: list = field(default_factory=lambda: [0.0, 0.0])
    mass_hat: float = 0.0                          # baseline: object-mass estimate
    ticks: int = 0

    def reset(self, n_axes: int, n_sets: int, theta0: float, k: int, delay: int,
              mass0: float = 0.0, arrays: bool = False) -> None:
        """Initial memory; ``arrays``: numpy buffers (for a compiled step), else lists."""
        d = max(delay, 1)
        self.theta = [[theta0] * n_sets for _ in range(n_axes)]
        self.d_hat = [0.0] * (2 * k)
        self.load_hat = [0.0, 0.0]
        self.pred_ring = [[0.0] * (2 * k + 1) for _ in range(d)]
        self.obs_ring = [[0.0] * 6 for _ in range(d)]
        self.counts = [0.0, 0.0]
        if arrays:
            for name in ("theta", "d_hat", "load_hat", "pred_ring", "obs_ring", "counts"):
                setattr(self, name, np.array(getattr(self, name), dtype=float))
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
        ``compiled`` as in :class:`~dualarm_sim.model.chain.MultiArmSystem`."""
        m = model_object_mass if model_object_mass > 0.0 else sc.object.mass
        return MultiArmSystem(sc.arms, sc.object.replace(mass=m),
                              FrictionParams(viscous=0.0, coulomb=0.0), sc.sim.min_sin_elbow,
                              sc.reference.center, compiled)

    @staticmethod
    def _errors(meas: Measurement, ref: ReferenceSample, lam: float):
        """x_e, s, xdot_r, xddot_r of eqs. (15)-(16) (:func:`~dualarm_sim.control.law.tracking_errors`)."""
        return tracking_errors(meas.x, meas.xd, ref.x, ref.xd, ref.xdd, lam)

    @staticmethod
    def _closed_chain(terms, m_o: float, g: float):
        """D_a, C_a, G_a of eq. (14) (:func:`~dualarm_sim.control.law.closed_chain`), flat:
        ``(D11, D12, D22, C11, C12, C21, C22, G1, G2)``."""
        return closed_chain(terms, len(terms), m_o, g)

    def _torques(self, terms, ta0, ta1, F_fr, limit: float):
        """tau_i = J_i^T ((J_o^T)^+ tau_a + F_fr_i) of eq. (25), with an optional limit
        (:func:`~dualarm_sim.control.law.torques_into`): k (tau_1, tau_2) pairs."""
        k = self.k
        tau = [0.0] * (2 * k)
        self.out.saturated = torques_into(terms, k, ta0, ta1, F_fr, limit, tau)
        return [(tau[i], tau[i + 1]) for i in range(0, 2 * k, 2)]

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

    def __init__(self, params: ControllerParams, model: MultiArmSystem, wrench_delay_steps: int = 1,
                 compiled_step: bool = False):
        self.params = params
        self.compiled_step = compiled_step and model.compiled
        super().__init__(model, wrench_delay_steps)
        self.set_params(params)
        k, m = self.k, len(params.fuzzy_centers)
        self._tau = jit.scratch(2 * k, self.compiled_step)
        if self.compiled_step:
            self._step = jit.compiled_form(fsmc_kernel)
            self._zeta = np.zeros((2, m))
            self._work = np.zeros((4, 2 * k))
            self._T = np.zeros(20 * k)
            self._T2 = self._T.reshape(k, 20)
            o = self.out
            o.s, o.e, o.F_hat, o.tau_a, o.e_FI = (np.zeros(len(v)) for v in (o.s, o.e, o.F_hat, o.tau_a, o.e_FI))
        else:
            self._step = fsmc_step
            self._zeta = [[0.0] * m for _ in range(2)]
            self._work = [[0.0] * (2 * k) for _ in range(4)]

    @classmethod
    def from_scenario(cls, sc: Scenario, compiled: bool | None = None,
                      compiled_step: bool = False) -> "FuzzySlidingModeController":
        """The scenario's controller; ``compiled`` for its model's kernels, ``compiled_step``
        to run the step itself compiled (numpy state buffers; needs a compiled model)."""
        return cls(sc.controller, cls.controller_model(sc, sc.controller.model_object_mass, compiled),
                   sc.sim.wrench_delay_steps, compiled_step)

    def reset(self) -> None:
        p = self.params
        self.state.reset(2, len(p.fuzzy_centers), p.theta0, self.k, self.wrench_delay_steps,
                         arrays=getattr(self, "compiled_step", False))
        self._bufs = None  # the step's state and output buffers, bound at the next update

    def _bind(self) -> tuple:
        """The step's buffer arguments, looked up once (they are updated in place)."""
        st, out = self.state, self.out
        self._bufs = (st.theta, self._zeta, st.d_hat, st.load_hat, st.pred_ring, st.obs_ring, st.counts,
                      out.s, out.e, out.F_hat, out.tau_a, out.e_FI, self._work, self._tau)
        return self._bufs

    def set_params(self, params: ControllerParams) -> None:
        """Change gains at run time; the adaptive weights are kept."""
        self.params = params
        self._P = step_params(params, self.model.m_o, self.model.g)
        self._centers = (np.array(params.fuzzy_centers, dtype=float) if self.compiled_step
                         else tuple(float(c) for c in params.fuzzy_centers))

    def update(self, t: float, dt: float, meas: Measurement, ref: ReferenceSample):
        """One control period: returns the joint torques, a list of k (tau_1, tau_2) pairs.

        Implements eqs. (15)-(20) for the position part and (23)-(25) for the internal
        force (:func:`~dualarm_sim.control.law.fsmc_step`); ``self.out`` holds the
        diagnostics, ``self.state`` the memory.
        """
        k = self.k
        tau = self._tau
        if self.compiled_step:
            model = self.model
            A, g, frj = model._kargs[0], model.g, model._kargs[3]
            arm = closed_chain_object_terms(A, float(g), frj, tuple(meas.q), tuple(meas.qd), self._T)
            if arm >= 0:
                a = model.arms[arm]
                raise a.reach_error(*a.fk(*meas.q[arm]), "is singular at")
            T, F_e, x, xd = self._T2, np.array(meas.F_e, dtype=float), tuple(meas.x), tuple(meas.xd)
            r_x, r_xd, r_xdd, F_Id = tuple(ref.x), tuple(ref.xd), tuple(ref.xdd), np.array(ref.F_Id, dtype=float)
        else:
            T, F_e, x, xd = self.model.terms_from_joints(meas.q, meas.qd), meas.F_e, meas.x, meas.xd
            r_x, r_xd, r_xdd, F_Id = ref.x, ref.xd, ref.xdd, ref.F_Id
        self.out.saturated = self._step(self._P, self._centers, T, k, x, xd, F_e, r_x, r_xd, r_xdd, F_Id, dt,
                                        self._bufs or self._bind())
        self.state.ticks += 1
        if self.compiled_step:
            tau = tau.tolist()
        taus = []
        for i in range(0, 2 * k, 2):
            taus.append((tau[i], tau[i + 1]))
        return taus


@jit.kernel
def fsmc_kernel(P, centers, T, k, x, xd, F_e, r_x, r_xd, r_xdd, F_Id, dt, bufs):
    """:func:`~dualarm_sim.control.law.fsmc_step` as an entry point (a compiled step)."""
    return fsmc_step(P, centers, T, k, x, xd, F_e, r_x, r_xd, r_xdd, F_Id, dt, bufs)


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

    def set_params(self, params: BaselineParams) -> None:
        """Change gains at run time; the mass estimate is kept."""
        self.params = params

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


def controller_params(sc: Scenario) -> ControllerParams | BaselineParams:
    """The section of ``sc`` that the controller :func:`make_controller` builds reads: what its
    ``set_params`` takes when a scenario changes at run time."""
    return sc.baseline if sc.method == "baseline" else sc.controller


def make_controller(sc: Scenario, compiled: bool | None = None):
    """The controller a scenario asks for (``method``); ``compiled`` for its model's kernels.

    Every controller answers ``reset()``, ``set_params(controller_params(sc))`` and
    ``update(t, dt, meas, ref)``.
    """
    if sc.method == "baseline":
        return AdaptivePositionController.from_scenario(sc, compiled)
    return FuzzySlidingModeController.from_scenario(sc, compiled)
