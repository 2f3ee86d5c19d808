"""MuJoCo as the plant: the cell's MJCF (:mod:`dualarm_sim.model.mjcf`, or the user's ``plant.mjcf``)
behind the interface of :mod:`dualarm_sim.model.plant`.

MuJoCo integrates every joint (each arm's two hinges, the object's slides) with its own
integrator, and holds the grasps as soft ``connect`` equality constraints: the solver
finds the constraint forces f_i that pull each end effector back toward its grasp point
with the impedance ``plant.solref_*``/``plant.solimp`` sets, so the grasps give a little
(the constraint violation, a figure of every run). The wrench of grasp i is that force:
the connect's rows of ``efc_force`` are the force the constraint applies to its first
site (the end effector) along the world axes, so the end effector applies F_e_i = -f_i to
the object (checked against the analytic engine's eq. (1) on the same state,
tests/test_mujoco.py).

The controller still measures what the plant node publishes: the hinges' angles and
rates, the object's pose and twist from its own joints (not from the arms' kinematics:
with soft grasps they differ by the violation), and the wrenches.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_sim.errors import ParameterError
from dualarm_sim.model.mjcf import cell_xml, joint_names
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.model.plant import PlantMeasurement, mujoco_module


class MujocoPlant:
    """The cell in MuJoCo (module docstring). ``plant.*`` sets its timestep, integrator and grasps."""

    engine = "mujoco"

    def __init__(self, sc: Scenario, xml: str | None = None):
        mj = self.mj = mujoco_module()
        p = sc.plant
        self.k = k = sc.k
        if xml is not None:
            model = mj.MjModel.from_xml_string(xml)
        elif p.mjcf:
            try:
                model = mj.MjModel.from_xml_path(p.mjcf)
            except ValueError as err:  # MuJoCo's parse and compile errors
                raise ParameterError(f"plant.mjcf = {p.mjcf!r} is not a MuJoCo model: "
                                     f"{str(err).splitlines()[0]}") from None
        else:
            model = mj.MjModel.from_xml_string(cell_xml(sc))
        model.opt.timestep = p.timestep
        model.opt.integrator = getattr(mj.mjtIntegrator, "mjINT_" + p.integrator.upper())
        self.model, self.data = model, mj.MjData(model)

        def need(kind, name):
            i = mj.mj_name2id(model, kind, name)
            if i < 0:
                where = p.mjcf or "the generated MJCF"
                raise ParameterError(f"plant.mjcf = {where!r} has no {kind.name[6:].lower()} named {name!r}: "
                                     f"the cell's names are documented in docs/mujoco.md")
            return i

        J = mj.mjtObj.mjOBJ_JOINT
        hinges = [need(J, n) for n in joint_names(k)]
        self._q_adr = [int(model.jnt_qposadr[j]) for j in hinges]
        self._v_adr = [int(model.jnt_dofadr[j]) for j in hinges]
        obj = [need(J, n) for n in ("object_x", "object_y")]
        self._xo_adr = [int(model.jnt_qposadr[j]) for j in obj]
        self._vo_adr = [int(model.jnt_dofadr[j]) for j in obj]
        phi = mj.mj_name2id(model, J, "object_phi")  # optional: a user's object may turn
        self._phi = (int(model.jnt_qposadr[phi]), int(model.jnt_dofadr[phi])) if phi >= 0 else None
        self._eq = [need(mj.mjtObj.mjOBJ_EQUALITY, f"grasp{i}") for i in range(1, k + 1)]
        for e in self._eq:
            if model.eq_type[e] != mj.mjtEq.mjEQ_CONNECT:
                raise ParameterError(f"plant.mjcf: equality {mj.mj_id2name(model, mj.mjtObj.mjOBJ_EQUALITY, e)!r} "
                                     f"is not a connect (a point grasp)")
            model.eq_solref[e] = (p.solref_timeconst, p.solref_dampratio)
            model.eq_solimp[e] = p.solimp
        S = mj.mjtObj.mjOBJ_SITE
        self._sites = [(need(S, f"arm{i}_grasp"), need(S, f"object_grasp{i}")) for i in range(1, k + 1)]
        # The hot path reads and writes through plain index lists (a 1 kHz node steps this).
        self._hinge_v = _slice_or_index(self._v_adr)
        self._eq_rows = None  # the connects' rows of efc_force: found at the first forward
        self._rk4 = p.integrator == "RK4"
        self._ik = MultiArmSystem.from_scenario(sc, compiled=False)  # the initial joint state (eq. 11)
        self.dt_default = sc.sim.dt
        self.reset(sc.initial.x, sc.initial.xdot)

    # ---------------------------------------------------------------- state
    def reset(self, x, xd) -> None:
        """The object at (x, xdot), the joints from IK (eq. 11), t = 0; the grasps exactly closed."""
        mj, m, d = self.mj, self.model, self.data
        mj.mj_resetData(m, d)
        qs, qds = self._ik.joint_state(x, xd)
        d.qpos[self._q_adr] = [v for q in qs for v in q]
        d.qvel[self._v_adr] = [v for q in qds for v in q]
        d.qpos[self._xo_adr] = x
        d.qvel[self._vo_adr] = xd
        d.qfrc_applied[:] = 0.0
        mj.mj_forward(m, d)
        self.F_e = self._wrenches()
        self.t = 0.0
        self._read_state()
        self.max_violation = self.constraint_violation()

    @property
    def state(self) -> tuple:
        """(qpos, qvel) copies: MuJoCo's whole state for this model (no actuators, no activation)."""
        return self.data.qpos.copy(), self.data.qvel.copy()

    def substeps(self, dt: float) -> int:
        n = round(dt / self.model.opt.timestep)
        if n < 1 or abs(n * self.model.opt.timestep - dt) > 1e-9 * dt:
            raise ParameterError(f"plant.timestep = {self.model.opt.timestep!r} does not divide the period "
                                 f"{dt!r} s: allowed dt / N for a whole N")
        return n

    def step(self, tau, dt: float) -> list:
        """Advance ``dt`` under joint torques ``tau`` (k pairs, N*m) held constant; returns this
        period's wrench sample: each grasp's F_e at its start, under ``tau`` (N, world axes)."""
        mj, m, d = self.mj, self.model, self.data
        n = self.substeps(dt)
        d.qfrc_applied[self._hinge_v] = [v for t in tau for v in t]
        mj.mj_forward(m, d)  # the constraint forces at the start, under tau
        F_e = self.F_e = self._wrenches()
        if self._rk4:  # mj_step is this forward and one RK4 step: that forward is done
            mj.mj_RungeKutta(m, d, 4)
            n -= 1
        for _ in range(n):
            mj.mj_step(m, d)
        self.t += dt
        self._read_state()
        v = self.constraint_violation()
        if v > self.max_violation:
            self.max_violation = v
        if not math.isfinite(sum(self._qpos) + sum(self._qvel)):
            raise ParameterError(f"MuJoCo's state became non-finite at t = {self.t:.4f} s "
                                 f"(plant.timestep = {m.opt.timestep:g} s too long for the grasps' solref?)")
        return F_e

    # ---------------------------------------------------------- measurements
    def _wrenches(self) -> list:
        """F_e_i = -f_i from the connect rows of ``efc_force`` (module docstring)."""
        d = self.data
        if self._eq_rows is None or self._eq_rows[0] != d.ne:  # MuJoCo puts the equality rows first
            eq_rows = d.efc_type == self.mj.mjtConstraint.mjCNSTR_EQUALITY
            rows = [np.flatnonzero(eq_rows & (d.efc_id == e))[:2].tolist() for e in self._eq]
            self._eq_rows = (d.ne, rows)
        f = d.efc_force.tolist()
        return [(-f[r[0]], -f[r[1]]) if len(r) == 2 else (0.0, 0.0) for r in self._eq_rows[1]]

    def _read_state(self) -> None:
        self._qpos, self._qvel = self.data.qpos.tolist(), self.data.qvel.tolist()

    def measure(self) -> PlantMeasurement:
        p, v = self._qpos, self._qvel
        q = [(p[a], p[b]) for a, b in zip(self._q_adr[::2], self._q_adr[1::2])]
        qd = [(v[a], v[b]) for a, b in zip(self._v_adr[::2], self._v_adr[1::2])]
        (xa, ya), (va, wa) = self._xo_adr, self._vo_adr
        phi, phid = (p[self._phi[0]], v[self._phi[1]]) if self._phi else (0.0, 0.0)
        return PlantMeasurement(self.t, q, qd, self.F_e, (p[xa], p[ya]), (v[va], v[wa]), phi, phid)

    def grasp_gaps(self) -> list:
        """Per grasp, end effector minus grasp point on the object (m, world axes): the violation."""
        sx = self.data.site_xpos.tolist()
        return [(sx[a][0] - sx[b][0], sx[a][1] - sx[b][1]) for a, b in self._sites]

    def constraint_violation(self) -> float:
        """Largest distance between an end effector and its grasp point now (m)."""
        return max(math.hypot(*g) for g in self.grasp_gaps())

    def energy(self) -> float:
        """Kinetic plus potential energy (J), MuJoCo's own (potential m g y: zero at y = 0)."""
        self.mj.mj_energyPos(self.model, self.data)
        self.mj.mj_energyVel(self.model, self.data)
        return float(self.data.energy[0] + self.data.energy[1])


def _slice_or_index(idx: list):
    """``idx`` as a slice when it is a run of consecutive indices (faster to assign), else itself."""
    if idx == list(range(idx[0], idx[0] + len(idx))):
        return slice(idx[0], idx[0] + len(idx))
    return idx
