"""The closed loop offline: results, streamed inputs, the loop (Python and compiled, on any plant engine).

Imports :mod:`dualarm_sim.reference` and below.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "simulator": ("simulate", "run_scenario"),
    "result": ("SimResult",),
    "inputs": ("InputBuffer", "StreamedReference"),
    "plant_loop": ("simulate_plant",),
})
