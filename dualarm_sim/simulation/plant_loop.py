"""The sampled-data closed loop of :func:`~dualarm_sim.simulation.simulator.simulate` on any plant of
:mod:`dualarm_sim.model.plant`: the path ``simulate`` takes when ``plant.engine`` is not
``analytic``.

Per period k it does what the generic loop of ``simulate`` does, in the same order (that
module's docstring gives the timing): the controller sees the plant's measurement at
t_k (joint angles and rates, the object's pose and twist) with the wrench sample of tick
k - ``sim.wrench_delay_steps``, its torque is held over the period while the plant steps,
and the period's wrench sample is the one the plant took at its start. On the analytic
plant it repeats ``simulate``'s generic loop to the bit (tests/test_plant_loop.py), so what
differs on MuJoCo is MuJoCo.

What the controller measures of the object is what the ROS controller node measures: on a
plant with soft grasps (MuJoCo), the object's state from the joint encoders
(:func:`~dualarm_sim.model.sensing.object_state_from_joints`), which differs from the object's
own state by the grasps' give; on the analytic plant the two agree to rounding, and the
object's own state is used (as ``simulate`` does). The arrays record the object's own state.
So the sim-clock graph on MuJoCo repeats this loop (tests/test_graph.py).

Beyond :class:`~dualarm_sim.simulation.simulator.SimResult`'s arrays, a run on a plant reports the
plant's own figures in ``result.plant_figures``: the engine, and the grasp constraints'
violation (the largest distance between an end effector and its grasp point, m) over the
run and at its end.
"""

from __future__ import annotations

import math
import random
import time as _time

from dualarm_sim.control.controllers import make_controller
from dualarm_sim.control.signals import Measurement
from dualarm_sim.errors import ParameterError, SimulationDiverged, WorkspaceError
from dualarm_sim.simulation.inputs import InputBuffer
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.model.engines import make_plant
from dualarm_sim.reference.trajectory import Reference
from dualarm_sim.simulation.result import Recorder, SimResult, check_divergence
from dualarm_sim.model.sensing import object_state_from_joints
from dualarm_sim.control.signals import add_noise


def simulate_plant(sc: Scenario, plant=None, controller=None, reference: Reference | None = None,
                   duration: float | None = None) -> SimResult:
    """Run ``sc`` closed loop on ``plant`` (default: :func:`~dualarm_sim.model.engines.make_plant`).

    Returns a :class:`SimResult` with ``plant_figures`` set; raises as ``simulate`` does.
    """
    simp = sc.sim
    plant = plant if plant is not None else make_plant(sc)
    ctrl = controller or make_controller(sc)
    ref = reference or Reference(sc.reference)
    ctrl.reset()
    dt = simp.dt
    n = int(round((duration if duration is not None else simp.duration) / dt))
    k = plant.k
    theta_m = len(sc.controller.fuzzy_centers)
    rng = random.Random(simp.seed)
    np_, nv, nw = simp.noise_position, simp.noise_velocity, simp.noise_wrench
    noisy = np_ > 0.0 or nv > 0.0 or nw > 0.0
    internal_force = MultiArmSystem.internal_force
    encoders = plant.engine != "analytic"  # soft grasps: the object as the joints see it
    geometry = MultiArmSystem.from_scenario(sc, compiled=False) if encoders else None
    inputs = InputBuffer(k, simp.wrench_delay_steps, simp.state_delay_steps, keep=1)
    inputs.add_wrenches(-1, plant.measure().F_e)  # held at rest under no torque before t = 0
    rec = Recorder()
    R = rec.rows
    violation = []
    out = getattr(ctrl, "out", None)
    cstate = getattr(ctrl, "state", None)
    zeros2 = (0.0, 0.0)
    no_theta = (0.0,) * (2 * theta_m)
    isfinite = math.isfinite
    wall0 = _time.perf_counter()
    t = 0.0
    try:
        for step in range(n):
            t = step * dt
            m = plant.measure()
            x, xd, qs, qds = tuple(m.x), tuple(m.xd), m.q, m.qd
            x_s, xd_s = object_state_from_joints(geometry, qs, qds) if encoders else (x, xd)
            if simp.state_delay_steps > 0:
                inputs.add_state(step, (x_s, xd_s, qs, qds))
                k_m, (x_m, xd_m, q_m, qd_m) = inputs.state_for(step)
                t_m = k_m * dt
            else:
                t_m, x_m, xd_m, q_m, qd_m = t, x_s, xd_s, qs, qds
            F_m = inputs.wrench_for(step)
            if noisy:
                x_m, xd_m, q_m, qd_m, F_m = add_noise(rng, np_, nv, nw, x_m, xd_m, q_m, qd_m, F_m)
            r = ref.sample(t_m)
            tau = ctrl.update(t, dt, Measurement(t_m, x_m, xd_m, q_m, qd_m, F_m), r)
            for t0, t1 in tau:
                if not (isfinite(t0) and isfinite(t1)):
                    raise SimulationDiverged(t, f"controller returned a non-finite torque {tau}")
            violation.append(plant.constraint_violation())
            try:
                F_e = plant.step(tau, dt)
            except ParameterError as err:  # MuJoCo's state became non-finite
                raise SimulationDiverged(t + dt, str(err)) from None
            F_I = internal_force(F_e)
            rt = ref.sample(t) if t_m != t else r
            R["t"].append(t)
            R["x"].append(x)
            R["xd"].append(xd)
            R["x_d"].append(rt.x)
            R["xd_d"].append(rt.xd)
            R["q"].extend(qs)
            R["qd"].extend(qds)
            R["tau"].extend(tau)
            R["F_e"].extend(F_e)
            R["F_I"].extend(F_I)
            R["F_Id"].extend(rt.F_Id)
            R["s"].extend(out.s if out else zeros2)
            R["F_hat"].extend(out.F_hat if out else zeros2)
            th = getattr(cstate, "theta", None)
            if th and th[0]:
                for v in th:
                    R["theta"].extend(v)
            else:
                R["theta"].extend(no_theta)
            inputs.add_wrenches(step, F_e)
            check_divergence(t, x, rt, F_I, simp.divergence_error, simp.divergence_force)
            x_new = plant.measure().x
            if not (isfinite(x_new[0]) and isfinite(x_new[1])):
                raise SimulationDiverged(t + dt, f"object state became non-finite: x = {x_new}")
    except WorkspaceError as err:
        res = rec.result(sc, _time.perf_counter() - wall0, k, theta_m, (t, str(err)))
        res.plant_figures = _figures(plant, violation)
        raise SimulationDiverged(t, str(err), res) from err
    except SimulationDiverged as err:
        err.result = rec.result(sc, _time.perf_counter() - wall0, k, theta_m, (err.time, err.cause))
        err.result.plant_figures = _figures(plant, violation)
        raise
    res = rec.result(sc, _time.perf_counter() - wall0, k, theta_m)
    res.plant_figures = _figures(plant, violation)
    return res


def _figures(plant, violation) -> dict:
    """The plant's figures of a run: its engine and the grasps' violation (m)."""
    v = violation or [0.0]
    return {"engine": plant.engine,
            "constraint_violation_max_m": max(v),
            "constraint_violation_rms_m": math.sqrt(sum(e * e for e in v) / len(v)),
            "constraint_violation_end_m": plant.constraint_violation()}
