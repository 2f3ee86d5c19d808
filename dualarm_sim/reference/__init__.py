"""The reference: x_d(t) and F_Id(t) of a scenario, analytic or sampled.

Imports :mod:`dualarm_sim.control` (its signals) and below.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "Reference": "trajectory",
    "SampledTrajectory": "trajectory",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
