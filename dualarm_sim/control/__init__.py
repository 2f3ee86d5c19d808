"""The controllers: signals, the fuzzy approximator, the sliding-mode law (eqs. 15-33), the
controllers with one interface (reset, set_params, update), and the safe hold.

Imports :mod:`dualarm_sim.model` and below.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "FuzzySlidingModeController": "controllers",
    "AdaptivePositionController": "controllers",
    "make_controller": "controllers",
    "ControllerOutput": "controllers",
    "Measurement": "signals",
    "ReferenceSample": "signals",
    "add_noise": "signals",
    "SafeHoldSupervisor": "safety",
    "validate_trajectory": "safety",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
