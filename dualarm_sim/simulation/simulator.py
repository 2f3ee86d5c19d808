"""Sampled-data closed-loop simulation: control at 1/dt, torque held over each period,
RK4 plant integration with ``substeps`` steps per period.

Timing of one period k (t_k = k dt):

1. the controller measures the state at t_{k - state_delay_steps} and the wrench sampled
   at tick k - wrench_delay_steps (right after that tick's command took effect), with
   optional Gaussian noise; it evaluates the reference at the state's time (the pairing
   rule of :class:`~dualarm_sim.simulation.inputs.InputBuffer`, which the ROS controller node uses
   too);
2. it returns torques tau_k, held constant over [t_k, t_{k+1});
3. the plant integrates; the contact forces at t_k under tau_k are recorded (and are
   the wrench sample of tick k).

The run stops with :class:`~dualarm_sim.errors.SimulationDiverged` (carrying the
partial result, the time and the cause) when the object leaves the workspace, a value
becomes non-finite, |F_I - F_Id| exceeds ``sim.divergence_force`` or |x - x_d| exceeds
``sim.divergence_error``. No silent NaN is ever returned.
"""

from __future__ import annotations

import math
import random
import time as _time


from dualarm_sim import jit
from dualarm_sim.control.controllers import make_controller
from dualarm_sim.errors import SimulationDiverged, WorkspaceError
from dualarm_sim.simulation.inputs import InputBuffer
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.reference.trajectory import Reference
from dualarm_sim.simulation.result import Recorder, SimResult, check_divergence
from dualarm_sim.control.signals import Measurement, add_noise


def run_scenario(sc: Scenario, **kwargs) -> SimResult:
    """:func:`simulate` (``kwargs`` passed on), a divergence a result rather than an error.

    What every command that records runs does (``run``, ``reproduce``, a study's runs, the
    MuJoCo comparison): the result up to the stop, ``res.diverged`` and ``res.cause`` set.

    Raises
    ------
    SimulationDiverged
        Only one that carries no result.
    WorkspaceError
        If the initial state cannot be held.
    """
    try:
        return simulate(sc, **kwargs)
    except SimulationDiverged as err:
        if err.result is None:
            raise
        return err.result


def simulate(sc: Scenario, controller=None, reference: Reference | None = None,
             plant: MultiArmSystem | None = None, duration: float | None = None,
             compiled: bool | None = None) -> SimResult:
    """Run a scenario closed loop.

    Parameters
    ----------
    sc : Scenario
    controller : object with ``update(t, dt, meas, ref)`` and ``reset()``, optional
        Defaults to the scenario's method (:func:`~dualarm_sim.control.controllers.make_controller`).
        With none of ``controller``, ``reference`` and ``plant`` given, a fuzzy
        sliding-mode scenario runs through the compiled loop
        (:func:`~dualarm_sim.simulation.closed_loop.run`, same results) when numba is available;
        otherwise the loop below runs, in Python, calling ``controller.update``.
    reference : Reference, optional
    plant : MultiArmSystem, optional
        Defaults to the scenario's true plant; with ``plant.engine`` not ``analytic``, the
        engine's (:func:`~dualarm_sim.simulation.plant_loop.simulate_plant`).
    duration : float, optional
        Overrides ``sc.sim.duration`` (s).
    compiled : bool, optional
        Which loop runs, said here and nowhere else (no environment variable): None (the
        default) or True, the compiled loop for the scenario's own controller and
        reference and compiled plant kernels, when numba is installed; False, the loop
        below in Python with the plant's and the controller's kernels in Python too (the
        ROS nodes' form, what ``python -m dualarm_sim.bench --python`` times). Results
        are the same either way.

    Returns
    -------
    SimResult

    Raises
    ------
    SimulationDiverged
        With ``.result`` holding everything up to the stop.
    WorkspaceError
        If the initial state cannot be held.
    """
    if sc.plant.engine != "analytic" and plant is None:  # another engine: the loop on the plant interface
        from dualarm_sim.simulation.plant_loop import simulate_plant
        return simulate_plant(sc, None, controller, reference, duration)
    if (compiled is not False and controller is None and reference is None and plant is None
            and sc.method != "baseline" and jit.ENABLED):
        from dualarm_sim.simulation.closed_loop import run  # the scenario's own controller and reference: one kernel
        return run(sc, duration)
    simp = sc.sim
    plant = plant or MultiArmSystem.from_scenario(sc, compiled=compiled)
    ctrl = controller or make_controller(sc, compiled)
    ref = reference or Reference(sc.reference)
    ctrl.reset()
    dt = simp.dt
    n = int(round((duration if duration is not None else simp.duration) / dt))
    h = dt / simp.substeps
    k = plant.k
    theta_m = len(sc.controller.fuzzy_centers)
    rng = random.Random(simp.seed)
    np_, nv, nw = simp.noise_position, simp.noise_velocity, simp.noise_wrench
    noisy = np_ > 0.0 or nv > 0.0 or nw > 0.0

    x = tuple(float(v) for v in sc.initial.x)
    xd = tuple(float(v) for v in sc.initial.xdot)
    plant.check_reachable(x)
    zero_tau = [(0.0, 0.0)] * k
    # Before t = 0 the arms hold the object with no torque: the first wrench sample.
    _, F_e0 = plant.accel_and_forces(x, xd, zero_tau)
    # Rows are held no longer than the pairing needs (keep=1: the delay plus one), so they
    # die young, as the garbage collector expects.
    inputs = InputBuffer(k, simp.wrench_delay_steps, simp.state_delay_steps, keep=1)
    inputs.add_wrenches(-1, F_e0)
    rec = Recorder()
    R = rec.rows
    # Per-tick lookups hoisted out of the loop. The controller's ``out`` and ``state``
    # are updated in place by every update(), so they are looked up once.
    rec_t, rec_x, rec_xd, rec_x_d, rec_xd_d = (R[f].append for f in ("t", "x", "xd", "x_d", "xd_d"))
    rec_q, rec_qd, rec_tau, rec_F_e, rec_F_I, rec_F_Id, rec_s, rec_F_hat, rec_theta = (
        R[f].extend for f in ("q", "qd", "tau", "F_e", "F_I", "F_Id", "s", "F_hat", "theta"))
    out = getattr(ctrl, "out", None)
    cstate = getattr(ctrl, "state", None)
    zeros2 = (0.0, 0.0)
    no_theta = (0.0,) * (2 * theta_m)
    isfinite = math.isfinite
    update = ctrl.update
    sample = ref.sample
    joint_state = plant.joint_state
    advance = plant.advance
    internal_force = plant.internal_force
    wrench_for, add_wrenches = inputs.wrench_for, inputs.add_wrenches
    add_state, state_for = inputs.add_state, inputs.state_for
    substeps = simp.substeps
    state_delay = simp.state_delay_steps > 0
    div_error, div_force = simp.divergence_error, simp.divergence_force
    if getattr(plant, "compiled", False):
        plant.warm_up(x)  # numba loads (or compiles) the kernels here: a run's wall time leaves that out
    wall0 = _time.perf_counter()
    t = 0.0
    try:
        qs = None
        for step in range(n):
            t = step * dt
            if qs is None:  # the step's kernel gave them, unless the state left the workspace
                qs, qds = joint_state(x, xd)
            if state_delay:
                add_state(step, (x, xd, qs, qds))
                k_m, (x_m, xd_m, q_m, qd_m) = state_for(step)
                t_m = k_m * dt
            else:
                t_m, x_m, xd_m, q_m, qd_m = t, x, xd, qs, qds
            F_m = wrench_for(step)
            if noisy:
                x_m, xd_m, q_m, qd_m, F_m = add_noise(rng, np_, nv, nw, x_m, xd_m, q_m, qd_m, F_m)
            r = sample(t_m)
            tau = update(t, dt, Measurement(t_m, x_m, xd_m, q_m, qd_m, F_m), r)
            for t0, t1 in tau:
                if not (isfinite(t0) and isfinite(t1)):
                    raise SimulationDiverged(t, f"controller returned a non-finite torque {tau}")
            x_new, xd_new, F_e, qs_new, qds_new = advance(x, xd, tau, h, substeps)
            F_I = internal_force(F_e)
            # Record the state at t with what was applied over [t, t + dt).
            rt = sample(t) if t_m != t else r
            rec_t(t)
            rec_x(x)
            rec_xd(xd)
            rec_x_d(rt.x)
            rec_xd_d(rt.xd)
            rec_q(qs)
            rec_qd(qds)
            rec_tau(tau)
            rec_F_e(F_e)
            rec_F_I(F_I)
            rec_F_Id(rt.F_Id)
            rec_s(out.s if out else zeros2)
            rec_F_hat(out.F_hat if out else zeros2)
            th = getattr(cstate, "theta", None)
            if th and th[0]:
                for v in th:
                    rec_theta(v)
            else:
                rec_theta(no_theta)
            add_wrenches(step, F_e)
            check_divergence(t, x, rt, F_I, div_error, div_force)
            if not (isfinite(x_new[0]) and isfinite(x_new[1])
                    and isfinite(xd_new[0]) and isfinite(xd_new[1])):
                raise SimulationDiverged(t + dt, f"object state became non-finite: x = {x_new}, xdot = {xd_new}")
            x, xd, qs, qds = x_new, xd_new, qs_new, qds_new
    except WorkspaceError as err:
        res = rec.result(sc, _time.perf_counter() - wall0, k, theta_m, (t, str(err)))
        raise SimulationDiverged(t, str(err), res) from err
    except SimulationDiverged as err:
        err.result = rec.result(sc, _time.perf_counter() - wall0, k, theta_m, (err.time, err.cause))
        raise
    return rec.result(sc, _time.perf_counter() - wall0, k, theta_m)
