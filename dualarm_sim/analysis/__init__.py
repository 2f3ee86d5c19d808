"""A run's arrays (one typed set, whatever the source), its figures of merit (MSE at the paper's
instants, settling times, internal-force error) and its run directory.

Imports :mod:`dualarm_sim.simulation` and below.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "summarize_result": "metrics",
    "summarize": "metrics",
    "mse_at_instants": "metrics",
    "settling_time": "metrics",
    "internal_force_error": "metrics",
    "tracking_lost": "metrics",
    "summarize_arrays": "metrics",
    "RunArrays": "run_arrays",
    "save_result": "runfile",
    "load_result": "runfile",
    "read_summary": "runfile",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
