"""The parameter schema: every bad value is refused with its name, value and range."""

import pytest

from dualarm_sim.errors import ParameterError
from dualarm_sim.params.scenario import (CONFIG_DIR, ControllerParams, SimParams, load_scenario, schema_rows,
                                scenario_from_dict, scenario_to_dict)


@pytest.mark.parametrize("kwargs, message", [
    ({"k_d": -1.0}, r"controller\.k_d = -1\.0 is out of range: allowed \[0, 2000\] N\*s/m"),
    ({"lambda_": 0.0}, r"controller\.lambda_ = 0\.0 is out of range: allowed \(0, 500\]"),
    ({"K_I": 1e12}, r"controller\.K_I = 1000000000000\.0 is out of range: allowed \[0, 100\]"),
    ({"torque_limit": 1e9}, r"controller\.torque_limit = 1000000000\.0 is out of range: allowed \[0, 10000\]"),
    ({"K_I": float("nan")}, r"controller\.K_I = nan is not finite"),
    ({"switching": "tanh"}, r"controller\.switching = 'tanh' is not allowed: one of 'sign', 'saturation'"),
    ({"w": "2"}, r"controller\.w = '2' is not a number"),
    ({"fuzzy_centers": 0.3}, r"controller\.fuzzy_centers = 0\.3 is not a list"),
])
def test_controller_params_refuse_bad_values(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        ControllerParams(**kwargs)


def test_sim_params_bounds():
    with pytest.raises(ParameterError, match=r"sim\.substeps = 0 is out of range: allowed \[1, 1000\]"):
        SimParams(substeps=0)
    with pytest.raises(ParameterError, match=r"sim\.substeps = 1\.5 is not an integer"):
        SimParams(substeps=1.5)


def test_every_config_scenario_loads():
    files = sorted((CONFIG_DIR / "scenarios").glob("*.yaml"))
    assert files
    for f in files:
        sc = load_scenario(f)
        assert sc.k >= 2


def test_round_trip_through_dict(paper):
    assert scenario_from_dict(scenario_to_dict(paper)) == paper


def test_yaml_errors_name_the_place(paper):
    d = scenario_to_dict(paper)
    d["arms"][1]["link_lengths"] = [1.0, -1.0]
    with pytest.raises(ParameterError, match=r"arms\[1\]\.link_lengths\[1\] = -1\.0 is out of range"):
        scenario_from_dict(d)
    d = scenario_to_dict(paper)
    d["controller"]["kd"] = 3
    with pytest.raises(ParameterError, match=r"controller: unknown parameter\(s\) kd"):
        scenario_from_dict(d)
    d = scenario_to_dict(paper)
    d["reference"]["F_Id"] = [5.0, 5.0, -5.0, -4.0]
    with pytest.raises(ParameterError, match=r"not an internal force: its sum \(0, 1\) N must be 0"):
        scenario_from_dict(d)
    with pytest.raises(ParameterError, match="scenario 'nope' not found"):
        load_scenario("nope")


def test_overrides_validate(paper):
    assert paper.with_overrides({"controller.K_I": 0.5}).controller.K_I == 0.5
    with pytest.raises(ParameterError, match=r"controller\.K_I = -0\.5 is out of range"):
        paper.with_overrides({"controller.K_I": -0.5})
    with pytest.raises(ParameterError, match="is not a parameter"):
        paper.with_overrides({"controller.nothing": 1})


def test_schema_rows_cover_units_and_descriptions():
    rows = list(schema_rows())
    names = {r[0] for r in rows}
    assert {"controller.K_I", "sim.dt", "arms[i].base", "reference.F_Id"} <= names
    assert all(spec.description for _, _, spec in rows)


def test_generated_params_files_and_parameter_page_are_up_to_date():
    from dualarm_ros.docgen import generate as gen_docs

    assert gen_docs.main(["--check"]) == 0


def test_ros_params_files_load_as_scenarios():
    """Each config/ros file holds exactly the scenario it was generated from."""
    import yaml

    from dualarm_sim.params.scenario import CONFIG_DIR, scenario_to_dict

    for f in sorted((CONFIG_DIR / "ros").glob("*.yaml")):
        flat = yaml.safe_load(f.read_text())["/**"]["ros__parameters"]
        sc = load_scenario(flat["scenario"])
        d = scenario_to_dict(sc)
        assert flat["controller.K_I"] == d["controller"]["K_I"]
        assert flat["arm2.base"] == d["arms"][1]["base"]
        assert len([k for k in flat if k.startswith("arm") and k.endswith(".base")]) == sc.k


def test_the_size_of_a_run_is_bounded_before_anything_starts(paper):
    """An hour of plant time, 8 arms, 4e6 ticks (docs: msg_docs/parameters.md, SECURITY.md):
    before these bounds a long duration reached np.zeros(n x ...) and a MemoryError."""
    assert paper.with_overrides({"sim.duration": 3600.0}).sim.duration == 3600.0
    with pytest.raises(ParameterError, match=r"^sim\.duration = 3600\.5 is out of range: allowed \(0, 3600\] s$"):
        paper.with_overrides({"sim.duration": 3600.5})
    with pytest.raises(ParameterError, match=r"^sim\.duration = 1e\+300 is out of range"):
        paper.with_overrides({"sim.duration": 1e300})
    with pytest.raises(ParameterError, match=r"^sim\.duration / sim\.dt = 1000 s / 1e-05 s = 1e\+08 ticks: "
                                             r"allowed at most 4,000,000$"):
        paper.with_overrides({"sim.duration": 1000.0, "sim.dt": 1e-5})
    data = scenario_to_dict(paper)
    arm = data["arms"][0]
    for k, ok in ((8, True), (9, False), (1000, False)):
        data.update(arms=[arm] * k, reference=dict(data["reference"], F_Id=[0.0] * (2 * k), F_Id_step_time=0.0))
        if ok:
            assert scenario_from_dict(data).k == k
        else:
            with pytest.raises(ParameterError, match=rf"^arms has {k} entries: allowed 2 to 8 arms$"):
                scenario_from_dict(data)


def test_run_all_refuses_a_duration_over_the_bound_in_one_line(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "dualarm_ros.run_all", "--duration", "7200", "--output",
                          str(tmp_path)], capture_output=True, text=True, timeout=120,
                         env={**__import__("os").environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert "--duration: sim.duration = 7200.0 is out of range: allowed (0, 3600] s" in out.stderr
