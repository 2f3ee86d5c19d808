"""Experiments: the reproduction, its deviations, replays of recordings, cross-checks on
MuJoCo, and parameter studies (:mod:`dualarm_sim.experiments.study`).

Imports every layer below.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "read_recording": "replay",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
