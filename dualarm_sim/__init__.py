"""dualarm_sim: k planar arms holding one object, and the fuzzy adaptive sliding-mode
force/position controller of Zhu et al. (2023), as a pure numpy/scipy library.

This package never imports rclpy; ``dualarm_ros`` runs it as a ROS 2 graph. Its layers,
each a subpackage, import only those below them (``tests/test_layout.py``)::

    experiments   reproduce, deviations, replay, crosscheck, on_mujoco, study
    recordings    bags read without ROS: paths, metadata, MCAP, CDR, streams
    drawing       matplotlib set-up, figures, scene, animation
    analysis      run arrays, metrics, run directories
    simulation    result, inputs, the loop (Python and compiled, any plant engine)
    reference     x_d(t), F_Id(t)
    control       signals, fuzzy, the law, controllers, safe hold
    model         arm, closed chain, sensing, plant engines, MJCF
    params        schema, scenarios, plant parameters
    (cli: the commands' options)
    (errors, exports, jit, names, ticks: used by every layer)

The commands (``python -m dualarm_sim.run``, ``reproduce``, ``replay``, ``study``, ``bench``,
``export``) sit at the top. The common names are here, so a user's import is one line::

    from dualarm_sim import load_scenario, simulate
"""

from dualarm_sim.errors import DualarmError, ParameterError, SimulationDiverged, WorkspaceError
from dualarm_sim.exports import lazy_exports

_EXPORTS = {
    "Scenario": "params.scenario", "load_scenario": "params.scenario", "simulate": "simulation.simulator",
    "SimResult": "simulation.result", "summarize_result": "analysis.metrics",
    "MultiArmSystem": "model.chain", "make_controller": "control.controllers", "Reference": "reference.trajectory",
}
__all__ = ["DualarmError", "ParameterError", "SimulationDiverged", "WorkspaceError", *sorted(_EXPORTS)]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
