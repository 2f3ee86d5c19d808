"""Parameters and scenarios: the one schema (units, ranges, sources) and the scenario files.

Imports only :mod:`dualarm_sim.errors`.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "scenario": ("Scenario", "load_scenario", "bundled_scenarios", "check_overrides", "parse_override",
                 "scenario_from_dict", "scenario_to_dict", "schema_rows", "config_dir", "ros_params_file"),
    "plant": ("PlantParams",),
    "schema": ("Spec", "param", "check_value", "Validated"),
})
