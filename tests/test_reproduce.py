"""The reproduction keeps the paper's controller apart from ours (dualarm_sim.experiments.reproduce,
dualarm_sim.experiments.deviations): the main table's columns, the deviation table, the baseline table."""

import json
import sys

import pytest

from dualarm_sim.experiments import deviations
from dualarm_sim.experiments import reproduce
from dualarm_sim.errors import ParameterError
from dualarm_sim.model.plant import MUJOCO_MISSING


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    assert reproduce.main(["-o", str(out), "--duration", "2", "--study", "ablations", "--jobs", "2",
                           "--no-figures"]) == 0
    s = json.loads((out / "summary.json").read_text())
    s["_md"] = (out / "summary.md").read_text()
    return s


def test_the_main_table_has_the_paper_the_minimal_and_our_controller(summary):
    assert summary["columns"] == ["paper_claim_proposed", "paper_literal", "paper_minimal", "proposed",
                                  "proposed_mujoco", "baseline", "paper_claim_baseline"]
    assert set(summary["scenarios"]) == {"paper_literal", "paper_minimal", "proposed", "proposed_mujoco", "baseline"}
    assert "| figure of merit | paper claim (proposed) | paper_literal | paper_minimal | proposed | " \
           "proposed on MuJoCo | baseline | paper claim (baseline) |" in summary["_md"]


def test_the_mujoco_column_is_the_proposed_controller_on_mujoco(summary):
    """The same controller and gains on the other engine: close to the analytic figures, not
    equal to them, with the grasps' give reported (measured 9.3e-9 m over 2 s)."""
    pytest.importorskip("mujoco")
    ours, on_mujoco = summary["scenarios"]["proposed"], summary["scenarios"]["proposed_mujoco"]
    assert on_mujoco["diverged"] is False and on_mujoco["settling_time_s"] == pytest.approx(ours["settling_time_s"],
                                                                                           abs=0.005)
    assert on_mujoco["mse"] != ours["mse"] and max(on_mujoco["mse"]) < 1e-8
    assert on_mujoco["internal_force_error_rms_N"] < 0.1 and on_mujoco["internal_force_error_max_N"] < 1.0
    assert 0.0 < on_mujoco["constraint_violation_max_m"] < 1e-6 and "constraint_violation_max_m" not in ours
    assert "| grasp constraint violation max (m) |" in summary["_md"]


def test_without_mujoco_the_column_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails
    assert reproduce.main(["-o", str(tmp_path), "--duration", "0.05", "--jobs", "1", "--no-figures"]) == 0
    col = json.loads((tmp_path / "summary.json").read_text())["scenarios"]["proposed_mujoco"]
    assert col == {"unavailable": MUJOCO_MISSING}
    assert f"proposed on MuJoCo: {MUJOCO_MISSING}" in (tmp_path / "summary.md").read_text()


def test_paper_literal_diverges_and_paper_minimal_does_not(summary):
    sc = summary["scenarios"]
    assert sc["paper_literal"]["diverged"] is True and sc["paper_literal"]["diverged_at_s"] < 0.05
    assert sc["paper_minimal"]["diverged"] is False
    assert max(sc["paper_minimal"]["error_at_1s_m"]) < 0.02      # tracking by t = 1 s
    # the current-F_I law without feed-forward leaves F_Im / (1 + K_I), far above proposed's
    assert sc["paper_minimal"]["internal_force_error_rms_N"] > 10 * sc["proposed"]["internal_force_error_rms_N"]


def test_paper_minimal_is_the_printed_law_plus_only_the_minimal_deviations():
    changed = {k: v for k, v in deviations.PAPER_MINIMAL.items() if deviations.PAPER_LITERAL[k] != v}
    assert changed == {"controller.internal_force": "instantaneous"}
    assert [d.name for d in deviations.DEVIATIONS if d.minimal] == ["internal force on the current F_I"]


def test_each_deviation_row_has_both_effects_on_both_plants(summary):
    rows = summary["deviations"]
    assert list(rows) == [d.name for d in deviations.DEVIATIONS]
    for name, r in rows.items():
        assert r["parameters"] and r["why"], name
        for plant in ("nominal", "robust"):
            for effect in ("literal", "alone", "removed"):
                assert isinstance(r[plant][effect]["diverged"], bool), (name, plant, effect)
    # Without the current-F_I law the printed one runs on the one-period-old wrench: K_I = 5 > 1.
    # The minimal set: the printed law stays stable with its deviations alone and no other one
    # (the feed-forward law builds on the current-F_I law, so it keeps it stable too).
    minimal = {d.name for d in deviations.DEVIATIONS if d.minimal}
    for d in deviations.DEVIATIONS:
        stable = d.minimal or d.builds_on in minimal
        assert rows[d.name]["nominal"]["literal"]["diverged"] is not stable, d.name
    current = rows["internal force on the current F_I"]
    assert all(current[p][e]["diverged"] for p in ("nominal", "robust") for e in ("alone", "removed"))
    # Every other deviation, added to paper_minimal or removed from proposed, stays stable.
    for name, r in rows.items():
        if name != "internal force on the current F_I":
            assert not any(r[p][e]["diverged"] for p in ("nominal", "robust") for e in ("alone", "removed")), name
    assert summary["deviation_references"]["proposed"]["nominal"]["mse"] == summary["scenarios"]["proposed"]["mse"]


def test_the_deviations_account_for_every_difference_from_the_printed_law(paper):
    params = deviations.deviation_parameters(paper)
    diff = deviations.scenario_diff(paper.with_overrides(deviations.PAPER_LITERAL), paper)
    assert set(diff) == {k for p in params.values() for k in p}
    assert params["internal-force feed-forward"] == {"controller.internal_force": ["instantaneous", "feedforward"]}
    assert params["load observer beta = 0.5"] == {"controller.load_observer": [0.0, 0.5]}
    with pytest.raises(ParameterError, match="controller.switching"):
        deviations.deviation_parameters(paper.with_overrides({"controller.switching": "saturation"}))


def test_scenario_diff_names_what_differs(paper):
    assert deviations.scenario_diff(paper, paper) == {}
    assert deviations.scenario_diff(paper, paper.with_overrides({"controller.K_I": 2.0, "arm2.elbow": "down"})) \
        == {"controller.K_I": (5.0, 2.0), "arm2.elbow": ("up", "down")}


def test_the_baseline_table_has_every_variant_and_the_main_baseline(summary):
    base = summary["baseline_study"]
    assert list(base) == list(deviations.BASELINE_VARIANTS)
    assert base["as implemented"]["mse"] == summary["scenarios"]["baseline"]["mse"]
    assert not any(m["diverged"] for m in base.values())
    # Without its object model and without adaptation the object's weight is left to k_d s.
    assert base["no adaptation, no object model (not adaptive: a bound)"]["mse"][1] > \
        100 * base["as implemented"]["mse"][1]
    assert "## The comparison method (ref. [29])" in summary["_md"]


def test_the_ablations_run_on_both_plants(summary):
    abl = summary["ablations"]
    assert set(abl) == {"nominal", "robust"}
    assert list(abl["nominal"]) == list(abl["robust"]) == [*deviations.ABLATIONS, "baseline"]
    assert "robustness" not in summary      # one name: dualarm-study robustness is the 1000-run study
    # The unmodelled 1 kg is larger than w = 2 N: without the observer x2 is still off at t = 1 s.
    assert abl["robust"]["no load observer (the paper's structure)"]["mse"][1] > \
        100 * abl["robust"]["proposed"]["mse"][1]
