"""The cell: one planar arm (eqs. 1-4), the closed chain of k arms and the object (eqs. 5-14),
sensing, and the plant engines (our analytic model, MuJoCo) behind one interface.

Imports :mod:`dualarm_sim.params` and below.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "arm": ("PlanarArm",),
    "chain": ("MultiArmSystem",),
    "sensing": ("object_state_from_joints",),
    "plant": ("AnalyticPlant", "PlantMeasurement"),
    "mujoco": ("MujocoPlant",),
    "engines": ("make_plant",),
    "mjcf": ("cell_xml",),
})
