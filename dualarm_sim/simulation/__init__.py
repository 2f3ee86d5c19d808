"""The closed loop offline: results, streamed inputs, the loop (Python and compiled, on any plant engine).

Imports :mod:`dualarm_sim.reference` and below.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "simulate": "simulator",
    "SimResult": "result",
    "InputBuffer": "inputs",
    "StreamedReference": "inputs",
    "simulate_plant": "plant_loop",
    "run_scenario": "simulator",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
