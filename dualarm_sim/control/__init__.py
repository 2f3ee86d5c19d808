"""The controllers: signals, the fuzzy approximator, the sliding-mode law (eqs. 15-33), the
controllers with one interface (reset, set_params, update), and the safe hold.

Imports :mod:`dualarm_sim.model` and below.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "controllers": ("FuzzySlidingModeController", "AdaptivePositionController", "make_controller",
                    "ControllerOutput"),
    "signals": ("Measurement", "ReferenceSample", "add_noise"),
    "safety": ("SafeHoldSupervisor", "validate_trajectory"),
})
