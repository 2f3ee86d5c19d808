"""The cell: one planar arm (eqs. 1-4), the closed chain of k arms and the object (eqs. 5-14),
sensing, and the plant engines (our analytic model, MuJoCo) behind one interface.

Imports :mod:`dualarm_sim.params` and below.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "PlanarArm": "arm",
    "MultiArmSystem": "chain",
    "object_state_from_joints": "sensing",
    "AnalyticPlant": "plant",
    "PlantMeasurement": "plant",
    "MujocoPlant": "mujoco",
    "make_plant": "engines",
    "cell_xml": "mjcf",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
