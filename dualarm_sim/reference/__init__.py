"""The reference: x_d(t) and F_Id(t) of a scenario, analytic or sampled.

Imports :mod:`dualarm_sim.control` (its signals) and below.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "trajectory": ("Reference", "SampledTrajectory"),
})
