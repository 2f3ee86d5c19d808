"""A run's arrays (one typed set, whatever the source), its figures of merit (MSE at the paper's
instants, settling times, internal-force error) and its run directory.

Imports :mod:`dualarm_sim.simulation` and below.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "metrics": ("summarize_result", "summarize", "mse_at_instants", "settling_time", "internal_force_error",
                "tracking_lost", "summarize_arrays"),
    "run_arrays": ("RunArrays",),
    "runfile": ("save_result", "load_result", "read_summary"),
})
