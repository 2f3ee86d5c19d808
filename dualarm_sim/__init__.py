"""dualarm_sim: k planar arms holding one object, and the fuzzy adaptive sliding-mode
force/position controller of Zhu et al. (2023), as a pure numpy/scipy library.

This package never imports rclpy; ``dualarm_ros`` runs it as a ROS 2 graph.
"""

from .errors import DualarmError, ParameterError, SimulationDiverged, WorkspaceError
from .params import Scenario, load_scenario

__all__ = ["DualarmError", "ParameterError", "SimulationDiverged", "WorkspaceError",
           "Scenario", "load_scenario"]
