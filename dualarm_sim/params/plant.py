"""The schema's ``plant`` section: which engine integrates the cell, and MuJoCo's own settings.

``plant.engine: analytic`` is our closed-chain model (eqs. 1-14, :mod:`dualarm_sim.model.chain`),
rigid grasps, RK4 with ``sim.substeps`` steps a period. ``plant.engine: mujoco`` is MuJoCo
(:mod:`dualarm_sim.model.mujoco`): the same cell written as MJCF (:mod:`dualarm_sim.model.mjcf`),
grasps as soft ``connect`` equality constraints, friction as MuJoCo's joint damping and
``frictionloss``. The settings below are MuJoCo's (its documentation, "Solver parameters");
the analytic engine ignores them. The defaults are the settings the cross-check found to
agree best with the analytic engine (docs/mujoco.md).

>>> PlantParams(engine="bullet")
Traceback (most recent call last):
...
dualarm_sim.errors.ParameterError: plant.engine = 'bullet' is not allowed: one of 'analytic', 'mujoco'
>>> PlantParams(solimp=(0.9, 0.95, 0.001, 0.5, 0.5))
Traceback (most recent call last):
...
dualarm_sim.errors.ParameterError: plant.solimp[4] = 0.5 is out of range: allowed [1, 10] (power)
"""

from __future__ import annotations

from dataclasses import dataclass

from dualarm_sim.errors import ParameterError
from dualarm_sim.params.schema import Validated, param

#: MuJoCo's integrators (mjtIntegrator), as MJCF spells them.
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")

# Each component of solimp with its own range: (name, lo, hi, lo_open), MuJoCo's meaning.
_SOLIMP = (("d0", 1e-4, 0.9999, False), ("dwidth", 1e-4, 0.9999, False), ("width", 0.0, 1.0, True),
           ("midpoint", 0.0, 1.0, True), ("power", 1.0, 10.0, False))


@dataclass(frozen=True)
class PlantParams(Validated):
    """The plant's engine and MuJoCo's parameters (timestep, integrator, grasp constraint softness)."""

    SECTION = "plant"
    engine: str = param("analytic", "", "the engine that integrates the cell: our closed-chain model "
                        "(eqs. 1-14, rigid grasps) or MuJoCo (soft equality-constraint grasps; the extra "
                        "dualarm[mujoco])", choices=("analytic", "mujoco"))
    mjcf: str = param("", "path", "mujoco: the cell's MJCF file, its joints, grasp sites and object named "
                      "as docs/mujoco.md documents; empty: written from this scenario (dualarm_sim.model.mjcf)",
                      allowed="a readable MJCF file, or empty")
    timestep: float = param(0.0002, "s", "mujoco: its integration step; must divide sim.dt", lo=1e-6,
                            hi=0.01, source="our choice: docs/mujoco.md, the cross-check")
    integrator: str = param("RK4", "", "mujoco: its integrator", choices=INTEGRATORS,
                            source="our choice: docs/mujoco.md, the cross-check")
    solref_timeconst: float = param(0.002, "s", "mujoco: the grasp constraints' solref time constant "
                                    "(their stiffness; MuJoCo keeps it >= 2 timestep)", lo=0.0, lo_open=True,
                                    hi=1.0, source="our choice: docs/mujoco.md, the cross-check")
    solref_dampratio: float = param(1.0, "1", "mujoco: the grasp constraints' solref damping ratio",
                                    lo=0.0, lo_open=True, hi=100.0, source="MuJoCo's default")
    solimp: tuple = param((0.9999, 0.9999, 0.001, 0.5, 2.0), "1, 1, m, 1, 1", "mujoco: the grasp constraints' "
                          "solimp (d0, d_width, width, midpoint, power); MuJoCo's default (0.9, 0.95, ...) "
                          "regularises the grasp force about 10 % below the rigid one",
                          length=5, source="our choice: docs/mujoco.md, the cross-check",
                          allowed="d0, d_width [0.0001, 0.9999]; width (0, 1] m; midpoint (0, 1]; power [1, 10]")

    def __post_init__(self) -> None:
        super().__post_init__()
        for v, (what, lo, hi, lo_open) in zip(self.solimp, _SOLIMP):
            i = [s[0] for s in _SOLIMP].index(what)
            if v < lo or v > hi or (lo_open and v == lo):
                raise ParameterError(f"plant.solimp[{i}] = {v!r} is out of range: allowed "
                                     f"{'(' if lo_open else '['}{lo:g}, {hi:g}] ({what})")

    def substeps(self, dt: float) -> int:
        """MuJoCo steps per control period ``dt``; a ParameterError unless timestep divides dt."""
        n = round(dt / self.timestep)
        if n < 1 or abs(n * self.timestep - dt) > 1e-9 * dt:
            raise ParameterError(f"plant.timestep = {self.timestep!r} does not divide sim.dt = {dt!r}: "
                                 f"allowed dt / N for a whole N")
        return int(n)
