"""Parameters and scenarios: the one schema (units, ranges, sources) and the scenario files.

Imports only :mod:`dualarm_sim.errors`.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "Scenario": "scenario",
    "load_scenario": "scenario",
    "bundled_scenarios": "scenario",
    "check_overrides": "scenario",
    "parse_override": "scenario",
    "scenario_from_dict": "scenario",
    "scenario_to_dict": "scenario",
    "schema_rows": "scenario",
    "config_dir": "scenario",
    "ros_params_file": "scenario",
    "PlantParams": "plant",
    "Spec": "schema",
    "param": "schema",
    "check_value": "schema",
    "Validated": "schema",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
