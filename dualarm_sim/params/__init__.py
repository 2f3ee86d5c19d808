"""Parameters and scenarios: the one schema (units, ranges, sources), its sections, the
scenario files and the bundled configuration.

Imports only :mod:`dualarm_sim.errors`.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "scenario": ("Scenario", "load_scenario", "check_overrides", "parse_override", "scenario_from_dict",
                 "scenario_to_dict"),
    "sections": ("schema_rows", "parameter_names"),
    "bundled": ("bundled_scenarios", "config_dir", "ros_params_file"),
    "plant": ("PlantParams",),
    "schema": ("Spec", "param", "check_value", "Validated"),
})
