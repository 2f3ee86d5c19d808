"""The plant as one interface, whatever engine integrates it: state, measurements, ``step(tau, dt)``.

A plant holds the cell's state and advances it under joint torques held over one control
period. What it gives the controller is what the ROS plant node publishes
(``/joint_states``, ``/arm<i>/wrench``, the object's pose and twist): joint angles and
rates, one wrench per grasp, the object's pose and twist. Two engines implement it:

- :class:`AnalyticPlant`, our closed-chain model (:class:`~dualarm_sim.model.chain.MultiArmSystem`,
  eqs. 1-14): rigid grasps, RK4 with ``sim.substeps`` steps a period, the state (x, xdot);
- :class:`~dualarm_sim.model.mujoco.MujocoPlant`, MuJoCo on the MJCF of
  :mod:`dualarm_sim.model.mjcf`: soft grasp constraints, its own integrator, the state every
  joint's angle and rate.

:func:`dualarm_sim.model.engines.make_plant` builds the one ``plant.engine`` names.

>>> from dualarm_sim import load_scenario
>>> p = AnalyticPlant(load_scenario("paper"))
>>> m0 = p.measure()
>>> F = p.step([(0.0, 0.0), (0.0, 0.0)], 0.001)  # no torque: the wrench at the start of the period
>>> [round(f[1], 6) for f in F] == [round(f[1], 6) for f in m0.F_e], p.t
(True, 0.001)
"""

from __future__ import annotations

from dataclasses import dataclass

from dualarm_sim.errors import ParameterError, needs_extra
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.params.scenario import Scenario

#: The one line a user sees when MuJoCo is chosen but not installed.
MUJOCO_MISSING = needs_extra("plant.engine = 'mujoco' (MuJoCo)", "mujoco")


@dataclass(frozen=True)
class PlantMeasurement:
    """What the plant shows at time ``t`` (k arms; world frame W, SI units).

    Attributes
    ----------
    t : float, s
    q, qd : list of k (float, float)
        Joint angles (rad; q1 from the world x axis, q2 relative to link 1) and rates (rad/s).
    F_e : list of k (float, float)
        Force end effector i applies to the object at its grasp point (N, axes of W), as
        ``/arm<i>/wrench`` carries it (msg_docs/arm1_wrench.md): sampled at the start of the
        last period, right after that period's torque took effect (before any step: at rest,
        under no torque).
    x, xd : (float, float)
        The object's position p_WO (m) and velocity (m/s).
    phi, phid : float
        The object's angle (rad) and rate (rad/s) about z: 0 for the point-mass object of
        both built-in cells.
    """

    t: float
    q: list
    qd: list
    F_e: list
    x: tuple
    xd: tuple
    phi: float = 0.0
    phid: float = 0.0


class AnalyticPlant:
    """Our closed-chain model (eqs. 1-14) behind the plant interface.

    ``step`` is exactly what :func:`~dualarm_sim.simulation.simulator.simulate` does with
    :meth:`MultiArmSystem.advance` (``sim.substeps`` RK4 steps a period), so a loop over
    this plant repeats that loop's figures to the bit.
    """

    engine = "analytic"
    max_violation = 0.0  # the grasps' largest violation so far (m): rigid, none

    def __init__(self, sc: Scenario, system: MultiArmSystem | None = None):
        self.system = system or MultiArmSystem.from_scenario(sc)
        self.k = self.system.k
        self.substeps = sc.sim.substeps
        self.reset(sc.initial.x, sc.initial.xdot)

    def reset(self, x, xd) -> None:
        """The object at rest-or-moving state (x, xdot), the joints from IK (eq. 11), t = 0."""
        self.x = (float(x[0]), float(x[1]))
        self.xd = (float(xd[0]), float(xd[1]))
        self.system.check_reachable(self.x)
        self.t = 0.0
        self.qs, self.qds = self.system.joint_state(self.x, self.xd)
        self.F_e = self.system.accel_and_forces(self.x, self.xd, [(0.0, 0.0)] * self.k)[1]

    @property
    def state(self) -> tuple:
        """(x, xdot): the closed chain's whole state."""
        return self.x, self.xd

    def step(self, tau, dt: float) -> list:
        """Advance ``dt`` seconds under torques ``tau`` (k pairs, N*m) held constant.

        Returns the wrench sample of this period: each grasp's F_e at its start, under ``tau``.
        """
        x, xd, F_e, qs, qds = self.system.advance(self.x, self.xd, tau, dt / self.substeps, self.substeps)
        self.x, self.xd, self.F_e = x, xd, F_e
        self.qs, self.qds = qs, qds  # None out of reach: measure() raises, at the time it belongs to
        self.t += dt
        return F_e

    def measure(self) -> PlantMeasurement:
        if self.qs is None:
            self.qs, self.qds = self.system.joint_state(self.x, self.xd)  # the WorkspaceError
        return PlantMeasurement(self.t, self.qs, self.qds, self.F_e, self.x, self.xd)

    def constraint_violation(self) -> float:
        """Largest distance between an end effector and its grasp point (m): 0, the grasps are rigid."""
        return 0.0

    def energy(self) -> float:
        """Kinetic plus potential energy of arms and object (J), potential zero at y = 0."""
        return self.system.energy(self.x, self.xd)


def mujoco_module():
    """``mujoco``, or a ParameterError with :data:`MUJOCO_MISSING` (the extra to install)."""
    try:
        import mujoco
    except ImportError:
        raise ParameterError(MUJOCO_MISSING) from None
    return mujoco
