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

from dualarm_sim.exports import public_api

public_api(globals(), {
    "errors": ("DualarmError", "ParameterError", "SimulationDiverged", "WorkspaceError"),
    "params.scenario": ("Scenario", "load_scenario"),
    "simulation.simulator": ("simulate",),
    "simulation.result": ("SimResult",),
    "analysis.metrics": ("summarize_result",),
    "model.chain": ("MultiArmSystem",),
    "control.controllers": ("make_controller",),
    "reference.trajectory": ("Reference",),
})
