"""The offline closed loop of :func:`~dualarm_sim.simulation.simulator.simulate` as one kernel.

:func:`closed_loop` runs every control tick of a run with the scenario's own fuzzy
sliding-mode controller and reference, compiled with numba when it is available
(:mod:`dualarm_sim.jit`), from the same source as the Python form: the controller's step
is :func:`~dualarm_sim.control.law.fsmc_step`, the plant's the RK4 kernel of
:mod:`dualarm_sim.model.chain`. Per tick it does what the generic loop of ``simulate`` does, in
the same order (its docstring gives the timing):

- the measured state is the recorded state of tick max(k - state_delay_steps, 0) and the
  wrench the recorded F_e of tick max(k - wrench_delay_steps, -1), tick -1 being the
  object held at rest under zero torque (the pairing rule of
  :class:`~dualarm_sim.simulation.inputs.InputBuffer`; the record arrays are the rings, with one slot
  per tick);
- noise from a table drawn beforehand with the generic loop's ``random.Random(seed).gauss``
  calls in its order (:func:`noise_table`), so noisy runs keep their values;
- the reference from tables (:meth:`~dualarm_sim.reference.trajectory.Reference.table`);
- the divergence checks, returned as a status code, the tick and the arm, with the values
  in ``info``: :func:`run` raises :class:`~dualarm_sim.errors.SimulationDiverged` with the
  generic loop's message and the partial result.
"""

from __future__ import annotations

import math
import random
import time as _time

import numpy as np

from dualarm_sim import jit
from dualarm_sim.model.arm import IK_OK, IK_WHAT
from dualarm_sim.control.law import fsmc_step
from dualarm_sim.control.controllers import FuzzySlidingModeController
from dualarm_sim.errors import SimulationDiverged
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.model.chain_kernels import (arm_table, closed_chain_object_terms, closed_chain_step, internal_force_into,
                                             joint_state_into)
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.reference.trajectory import Reference
from dualarm_sim.simulation.result import SimResult, check_divergence

# The plant's kernels, called from inside this one (compiled in place).
_plant_step = jit.inline(jit.python_form(closed_chain_step))
_object_terms = jit.inline(jit.python_form(closed_chain_object_terms))

#: Status codes of :func:`closed_loop`: how the run ended.
DONE, UNREACHABLE, SINGULAR, BAD_TORQUE, STEP_UNREACHABLE, TRACKING, FORCE, NON_FINITE = range(8)


@jit.kernel
def closed_loop(plant_arms, m_o, g, frj, fro, ctrl_arms, g_c, frj_c, P, centers,
                n, dt, h, substeps, d_x, d_F, x0, x1, v0, v1, F_e0, R, F_Id, noise, sp, sv, sw,
                div_error, div_force, theta, zeta, d_hat, load_hat, pred_ring, obs_ring, counts, work,
                x_rec, xd_rec, q_rec, qd_rec, tau_rec, F_e_rec, F_I_rec, s_rec, F_hat_rec, theta_rec,
                buf, T_flat, q_m, qd_m, F_m, s, e, F_hat, tau_a, e_FI, tau, info):
    """Ticks 0..n-1 of the closed loop; returns ``(status, tick, arm)``.

    The plant's constants (``plant_arms`` .. ``fro``) and the controller model's
    (``ctrl_arms``, ``g_c``, ``frj_c``) as :class:`~dualarm_sim.model.chain.MultiArmSystem` binds
    them; ``P``, ``centers`` and the state buffers as :func:`fsmc_step` takes them;
    ``R`` (n, 6) and ``F_Id`` (n, 2k) the reference at each tick, ``noise`` (n, columns)
    the noise of each tick (x, q if ``sp``; xdot, qdot if ``sv``; F_e if ``sw``); the
    ``*_rec`` arrays get the rows of :class:`~dualarm_sim.simulation.simulator.SimResult`. On a
    stop ``info`` holds the values the message needs (:func:`run`).
    """
    k = len(plant_arms)
    n2 = 2 * k
    T = T_flat.reshape((k, 20))
    bufs = (theta, zeta, d_hat, load_hat, pred_ring, obs_ring, counts, s, e, F_hat, tau_a, e_FI, work, tau)
    jq = 4 + n2  # the joint state's block in buf
    need_joints = True
    for step in range(n):
        if need_joints:  # the step's kernel gave them, unless the state left the workspace
            status, arm = joint_state_into(plant_arms, x0, x1, v0, v1, buf, jq)
            if status != IK_OK:
                info[0], info[1], info[2] = x0, x1, status
                return UNREACHABLE, step, arm
        x_rec[step, 0], x_rec[step, 1] = x0, x1
        xd_rec[step, 0], xd_rec[step, 1] = v0, v1
        for i in range(k):
            j = jq + 4 * i
            q_rec[step, i, 0], q_rec[step, i, 1] = buf[j], buf[j + 1]
            qd_rec[step, i, 0], qd_rec[step, i, 1] = buf[j + 2], buf[j + 3]

        # What the controller sees (InputBuffer's rule), with noise in add_noise's order.
        km = step - d_x if step > d_x else 0
        kw = step - d_F
        F_src = F_e0 if kw < 0 else F_e_rec[kw]
        xm0, xm1, vm0, vm1 = x_rec[km, 0], x_rec[km, 1], xd_rec[km, 0], xd_rec[km, 1]
        for i in range(k):
            q_m[i, 0], q_m[i, 1] = q_rec[km, i, 0], q_rec[km, i, 1]
            qd_m[i, 0], qd_m[i, 1] = qd_rec[km, i, 0], qd_rec[km, i, 1]
            F_m[i, 0], F_m[i, 1] = F_src[i, 0], F_src[i, 1]
        c = 0
        if sp != 0.0:
            xm0 += noise[step, 0]
            xm1 += noise[step, 1]
            for i in range(k):
                q_m[i, 0] += noise[step, 2 + 2 * i]
                q_m[i, 1] += noise[step, 3 + 2 * i]
            c = 2 + n2
        if sv != 0.0:
            vm0 += noise[step, c]
            vm1 += noise[step, c + 1]
            for i in range(k):
                qd_m[i, 0] += noise[step, c + 2 + 2 * i]
                qd_m[i, 1] += noise[step, c + 3 + 2 * i]
            c += 2 + n2
        if sw != 0.0:
            for i in range(k):
                F_m[i, 0] += noise[step, c + 2 * i]
                F_m[i, 1] += noise[step, c + 1 + 2 * i]

        # The controller (eqs. 15-25) on the reference at the state's time.
        arm = _object_terms(ctrl_arms, g_c, frj_c, q_m, qd_m, T_flat)
        if arm >= 0:
            info[0], info[1] = q_m[arm, 0], q_m[arm, 1]
            return SINGULAR, step, arm
        fsmc_step(P, centers, T, k, (xm0, xm1), (vm0, vm1), F_m, (R[km, 0], R[km, 1]), (R[km, 2], R[km, 3]),
                  (R[km, 4], R[km, 5]), F_Id[km], dt, bufs)
        for i in range(n2):
            if not math.isfinite(tau[i]):
                return BAD_TORQUE, step, -1

        # The plant over [t, t + dt) under tau; the contact forces at t are tick k's wrench.
        status, arm = _plant_step(plant_arms, m_o, g, frj, fro, x0, x1, v0, v1, tau, h, substeps, buf)
        if status != IK_OK and arm >= 0:
            info[0], info[1], info[2] = buf[0], buf[1], status
            return STEP_UNREACHABLE, step, arm
        need_joints = status != IK_OK
        for i in range(k):
            tau_rec[step, i, 0], tau_rec[step, i, 1] = tau[2 * i], tau[2 * i + 1]
            F_e_rec[step, i, 0], F_e_rec[step, i, 1] = buf[4 + 2 * i], buf[5 + 2 * i]
        internal_force_into(F_e_rec[step], k, F_I_rec[step])
        s_rec[step, 0], s_rec[step, 1] = s[0], s[1]
        F_hat_rec[step, 0], F_hat_rec[step, 1] = F_hat[0], F_hat[1]
        for a in range(theta.shape[0]):
            for b in range(theta.shape[1]):
                theta_rec[step, a, b] = theta[a, b]

        # The divergence checks of result.check_divergence, then the new state's.
        if math.hypot(x0 - R[step, 0], x1 - R[step, 1]) > div_error:
            return TRACKING, step, -1
        worst = abs(F_I_rec[step, 0] - F_Id[step, 0])
        for i in range(1, n2):
            d = abs(F_I_rec[step, i] - F_Id[step, i])
            if d > worst:
                worst = d
        if not worst <= div_force:
            return FORCE, step, -1
        x0, x1, v0, v1 = buf[0], buf[1], buf[2], buf[3]
        if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(v0) and math.isfinite(v1)):
            info[0], info[1], info[2], info[3] = x0, x1, v0, v1
            return NON_FINITE, step, -1
    return DONE, n, -1


def noise_table(rng: random.Random, n: int, k: int, sp: float, sv: float, sw: float) -> np.ndarray:
    """The measurement noise of n ticks, one row each, drawn as the generic loop draws it
    (``rng.gauss(0, sigma)`` for x, q if sp; xdot, qdot if sv; F_e if sw; per arm in order)."""
    sigmas = [sp] * (2 + 2 * k) * bool(sp) + [sv] * (2 + 2 * k) * bool(sv) + [sw] * (2 * k) * bool(sw)
    if not sigmas or n == 0:
        return np.zeros((max(n, 1), 1))
    g = rng.gauss
    return np.array([g(0.0, s) for _ in range(n) for s in sigmas]).reshape(n, len(sigmas))


def run(sc: Scenario, duration: float | None = None, compiled: bool | None = None):
    """:func:`~dualarm_sim.simulation.simulator.simulate` of ``sc`` with its own controller and reference,
    through :func:`closed_loop` (compiled when ``compiled`` and numba allow; else its Python
    form). Same returns and errors as ``simulate``."""
    simp = sc.sim
    compiled = jit.ENABLED if compiled is None else bool(compiled) and jit.ENABLED
    plant = MultiArmSystem.from_scenario(sc, compiled=compiled)
    ctrl = FuzzySlidingModeController.from_scenario(sc, compiled=compiled)
    cm = ctrl.model
    ref = Reference(sc.reference)
    dt = simp.dt
    n = int(round((duration if duration is not None else simp.duration) / dt))
    k = plant.k
    m = len(sc.controller.fuzzy_centers)
    x = tuple(float(v) for v in sc.initial.x)
    xd = tuple(float(v) for v in sc.initial.xdot)
    plant.check_reachable(x)
    # Before t = 0 the arms hold the object with no torque: the first wrench sample.
    _, F_e0 = plant.accel_and_forces(x, xd, [(0.0, 0.0)] * k)
    sp, sv, sw = (float(v) for v in (simp.noise_position, simp.noise_velocity, simp.noise_wrench))
    noise = noise_table(random.Random(simp.seed), n, k, sp, sv, sw)
    R, F_Id = ref.table(n, dt, compiled), ref.internal_force_table(n, dt)
    d = max(simp.wrench_delay_steps, 1)
    st = (np.full((2, m), float(sc.controller.theta0)), np.zeros((2, m)), np.zeros(2 * k), np.zeros(2),
          np.zeros((d, 2 * k + 1)), np.zeros((d, 6)), np.zeros(2), np.zeros((4, 2 * k)))
    rec = (np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, k, 2)), np.zeros((n, k, 2)), np.zeros((n, k, 2)),
           np.zeros((n, k, 2)), np.zeros((n, 2 * k)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2, m)))
    tau = np.zeros(2 * k)
    info = np.zeros(4)
    scratch = (np.zeros(4 + 11 * k), np.zeros(20 * k), np.zeros((k, 2)), np.zeros((k, 2)), np.zeros((k, 2)),
               np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2 * k), tau, info)
    kern = jit.compiled_form(closed_loop) if compiled else jit.python_form(closed_loop)
    args = (*plant._kargs, arm_table(cm.arms, compiled), float(cm.g), cm._kargs[3],
            ctrl._P, np.array(sc.controller.fuzzy_centers, dtype=float),
            n, dt, dt / simp.substeps, simp.substeps, simp.state_delay_steps,
            simp.wrench_delay_steps, *x, *xd, np.array(F_e0, dtype=float), R, F_Id, noise,
            sp, sv, sw, simp.divergence_error, simp.divergence_force, *st, *rec, *scratch)
    if compiled:
        jit.ready(kern, *args)  # a run's wall time leaves numba's compilation (or cache load) out
    wall0 = _time.perf_counter()
    status, tick, arm = kern(*args)
    wall = _time.perf_counter() - wall0
    t = tick * dt
    rows = tick + 1 if status >= TRACKING else tick  # the generic loop records before those checks

    def result(diverged=None):
        v = [a[:rows] if rows == n else a[:rows].copy() for a in rec]
        res = SimResult(sc, np.arange(rows) * dt, v[0], v[1], R[:rows, 0:2].copy(), R[:rows, 2:4].copy(),
                        v[2], v[3], v[4], v[5], v[6], F_Id[:rows].copy(), v[7], v[8], v[9], wall_time=wall)
        if diverged is not None:
            res.diverged, res.diverged_at, res.cause = True, diverged[0], diverged[1]
        return res

    if status == DONE:
        return result()
    if status in (UNREACHABLE, STEP_UNREACHABLE, SINGULAR):
        if status == SINGULAR:
            a = cm.arms[arm]
            err = a.reach_error(*a.fk(float(info[0]), float(info[1])), "is singular at")
        elif status == UNREACHABLE:
            a = plant.arms[arm]
            err = a.reach_error(float(info[0]) + a.rx, float(info[1]) + a.ry, IK_WHAT[int(info[2])])
        else:
            err = plant.arms[arm].reach_error(float(info[0]), float(info[1]), IK_WHAT[int(info[2])])
        raise SimulationDiverged(t, str(err), result((t, str(err)))) from err
    if status == BAD_TORQUE:
        taus = tau.tolist()
        err = SimulationDiverged(t, f"controller returned a non-finite torque "
                                    f"{[(taus[i], taus[i + 1]) for i in range(0, 2 * k, 2)]}")
    elif status == NON_FINITE:
        x_new, xd_new = (float(info[0]), float(info[1])), (float(info[2]), float(info[3]))
        err = SimulationDiverged(t + dt, f"object state became non-finite: x = {x_new}, xdot = {xd_new}")
    else:
        try:  # the generic loop's own check, on the recorded row, gives the message
            check_divergence(t, rec[0][tick].tolist(), _Row(R[tick, 0:2].tolist(), F_Id[tick].tolist()),
                   rec[6][tick].tolist(), simp.divergence_error, simp.divergence_force)
            err = SimulationDiverged(t, "compiled loop stopped on a divergence check the Python form passes")
        except SimulationDiverged as found:
            err = found
    err.result = result((err.time, err.cause))
    raise err


class _Row:
    """The reference of one recorded tick, as :func:`~dualarm_sim.simulation.result.check_divergence` reads it."""

    def __init__(self, x, F_Id):
        self.x, self.F_Id = x, F_Id
