"""The paper's controller and ours, kept apart: the variants the reproduction runs.

Every variant is a set of dotted overrides (:meth:`~dualarm_sim.params.scenario.Scenario.with_overrides`)
on the scenario file (``config/scenarios/paper.yaml``), whose values stay as they are:

- :data:`PAPER_LITERAL`: the law exactly as printed (eqs. 17, 18, 20, 23 and the published
  gains), on the sampled set-up (1 kHz, the F/T wrench one period old).
- :data:`PAPER_MINIMAL`: the printed law with only the changes it needs to run stably on that
  set-up, each named in :data:`DEVIATIONS` with ``minimal=True``. The set was found by
  measurement: from paper_literal, each deviation alone; only the internal-force law on the
  current internal force keeps the run from diverging (docs/reproduction.md).
- the scenario file as it is: ``proposed``, our controller: paper_literal plus every deviation.
- :data:`ROBUST_PLANT`: the robustness study's plant (3 kg object, 2 kg model, 5x friction).
- :data:`ABLATIONS`: single changes to ``proposed``, run on both plants.
- :data:`BASELINE_VARIANTS`: readings of the comparison method (ref. [29]) closer to the
  paper's set-up, to see whether any comes near its figures.

:func:`deviation_runs` builds, for each deviation, its effect alone (added to paper_minimal,
or removed from it when paper_minimal has it) and its effect removed from ``proposed``, on
both plants; :func:`deviation_rows` turns their metrics into the deviation table.
"""

from __future__ import annotations

from dataclasses import dataclass

from dualarm_sim.errors import ParameterError
from dualarm_sim.params.scenario import SECTIONS, Scenario, scenario_to_dict

#: Everything as printed in the paper (applied on top of the scenario file).
PAPER_LITERAL = {
    "controller.switching": "sign",
    "controller.fuzzy_input": "position",
    "controller.adapt_gate": 0.0,
    "controller.internal_force": "paper",
    "controller.K_I": 5.0,
    "controller.load_observer": 0.0,
}

#: The robustness study's plant: 3 kg object (the controller's model keeps 2 kg), 5x friction.
ROBUST_PLANT = {
    "object.mass": 3.0,
    "controller.model_object_mass": 2.0,
    "friction.viscous": 0.5,
    "friction.coulomb": 0.5,
}

#: The two plants every deviation and ablation runs on.
PLANTS = {"nominal": {}, "robust": ROBUST_PLANT}


@dataclass(frozen=True)
class Deviation:
    """One way in which ``proposed`` differs from the printed law.

    Attributes
    ----------
    name : str
    overrides : dict
        Its parameters, with the values ``proposed`` uses.
    why : str
        What it is for (measured figures in docs/reproduction.md).
    minimal : bool
        Part of paper_minimal: the printed law does not run stably at 1 kHz without it.
    builds_on : str or None
        The deviation whose parameter value it replaces: removing it from ``proposed``
        returns to that one's value rather than to the printed one.
    """

    name: str
    overrides: dict
    why: str
    minimal: bool = False
    builds_on: str | None = None


#: Every deviation of ``proposed`` from :data:`PAPER_LITERAL`, in the order they apply.
DEVIATIONS = (
    Deviation("internal force on the current F_I", {"controller.internal_force": "instantaneous"},
              "law (23) on the F/T wrench of the previous period closes e(k) = -K_I e(k-1) + ..., "
              "unstable for K_I >= 1; applied to the current internal force (model prediction "
              "corrected by the measured model error, algebraic loop solved) it is stable for every "
              "K_I, so K_I = 5 stays", minimal=True),
    Deviation("internal-force feed-forward", {"controller.internal_force": "feedforward"},
              "also cancels the predicted motion-induced internal force F_Im, leaving only the "
              "model error / (1 + K_I)", builds_on="internal force on the current F_I"),
    Deviation("fuzzy input = position error", {"controller.fuzzy_input": "error"},
              "the printed input x_i (0.5-1.1 m) lies outside every set centred within +-pi/6; "
              "x_e sits in ZO after the transient, so the estimator integrates s"),
    Deviation("adaptation gate abs(s) <= 0.2 m/s", {"controller.adapt_gate": 0.2},
              "adapting always learns the reaching transient as friction (weights of several N) "
              "and carries it into the tracking phase"),
    Deviation("load observer beta = 0.5", {"controller.load_observer": 0.5},
              "beyond the paper: the load the model leaves out (mass error, friction), from the "
              "F/T wrenches and the arm model, fed forward beside F_hat"),
)

#: paper_literal plus the deviations it needs to run stably.
PAPER_MINIMAL = {**PAPER_LITERAL, **{k: v for d in DEVIATIONS if d.minimal for k, v in d.overrides.items()}}

#: Single changes to ``proposed``: which term makes the difference (both plants).
ABLATIONS = {
    "proposed": {},
    "no fuzzy estimate": {"controller.fuzzy": False},
    "fuzzy input = velocity": {"controller.fuzzy_input": "velocity"},
    "fuzzy input = position (printed)": {"controller.fuzzy_input": "position"},
    "adaptation always on (printed)": {"controller.adapt_gate": 0.0},
    "no robust term (w = 0)": {"controller.w": 0.0},
    "boundary layer sat(s/0.002)": {"controller.switching": "saturation",
                                    "controller.boundary_layer": 0.002},
    "internal force: instantaneous (no feed-forward)": {"controller.internal_force": "instantaneous"},
    "internal force: paper law, K_I = 0.5": {"controller.internal_force": "paper", "controller.K_I": 0.5},
    "no load observer (the paper's structure)": {"controller.load_observer": 0.0},
    "no load observer, no fuzzy estimate": {"controller.load_observer": 0.0, "controller.fuzzy": False},
    # Not the published gain: what adaptation alone needs to learn the unmodelled 9.8 N in time.
    "no load observer, Gamma = 0.002 (5x faster; not published)": {"controller.load_observer": 0.0,
                                                                   "controller.gamma": 0.002},
}

#: Readings of the comparison method (ref. [29]) on the nominal plant; "method" may name
#: the fuzzy controller for a row that shows what the same change does to it.
BASELINE_VARIANTS = {
    "as implemented": {},
    "friction per joint (eq. 1)": {"friction.space": "joint"},
    "100 Hz control (dt = 10 ms)": {"sim.dt": 0.01},
    # The schema's mass0 = 0 means "the model's mass": 1 mg stands for no object model.
    "no object model (m_hat(0) = 1 mg)": {"baseline.mass0": 1.0e-6},
    "friction per joint + 100 Hz + no object model": {"friction.space": "joint", "sim.dt": 0.01,
                                                      "baseline.mass0": 1.0e-6},
    "no adaptation, no object model (not adaptive: a bound)": {"baseline.mass0": 1.0e-6,
                                                               "baseline.gamma_mass": 0.0},
    "proposed, friction per joint (for comparison)": {"method": "fuzzy_smc", "friction.space": "joint"},
    "paper_minimal, friction per joint (for comparison)": {"method": "fuzzy_smc", **PAPER_MINIMAL,
                                                           "friction.space": "joint"},
}


def variant(base: Scenario, overrides: dict, method: str | None = None, name: str | None = None) -> Scenario:
    """``base`` with ``overrides``, and optionally another method and name."""
    sc = base.with_overrides(overrides)
    return sc.replace(method=method or sc.method, name=name or sc.name)


def scenario_diff(a: Scenario, b: Scenario) -> dict:
    """Every parameter in which two scenarios differ: dotted name -> (value in a, value in b)."""
    da, db = scenario_to_dict(a), scenario_to_dict(b)
    out = {}
    if da["method"] != db["method"]:
        out["method"] = (da["method"], db["method"])
    for i, (x, y) in enumerate(zip(da["arms"], db["arms"]), start=1):
        out.update({f"arm{i}.{k}": (x[k], y[k]) for k in x if x[k] != y[k]})
    for s in SECTIONS:
        out.update({f"{s}.{k}": (da[s][k], db[s][k]) for k in da[s] if da[s][k] != db[s][k]})
    return out


def deviation_parameters(base: Scenario) -> dict:
    """For each deviation, its parameters as ``{name: [value without it, value with it]}``
    (without it: the printed value, or that of the deviation it builds on).

    Raises ParameterError when ``base`` differs from paper_literal in a parameter no
    deviation names: then "proposed" would differ from the paper in a way the table hides.
    """
    diff = scenario_diff(base.with_overrides(PAPER_LITERAL), base)
    unnamed = sorted(set(diff) - {k for d in DEVIATIONS for k in d.overrides})
    if unnamed:
        raise ParameterError(f"the scenario differs from paper_literal in {', '.join(unnamed)}: allowed only "
                             f"the parameters of the named deviations ({', '.join(d.name for d in DEVIATIONS)})")
    return {d.name: {k: [_removal(d)[k], v] for k, v in d.overrides.items()} for d in DEVIATIONS}


def _removal(d: Deviation) -> dict:
    """The overrides that take ``d`` out of ``proposed``: the value it builds on, else the printed one."""
    prior = next((p.overrides for p in DEVIATIONS if p.name == d.builds_on), {})
    return {k: prior.get(k, PAPER_LITERAL[k]) for k in d.overrides}


def deviation_runs(base: Scenario) -> dict:
    """Scenarios of the deviation table, keyed ``dev:<plant>:<literal|alone|removed>:<name>``,
    plus ``dev:<plant>:paper_minimal`` and ``dev:<plant>:proposed``.

    *literal*: the deviation added to paper_literal (the measurement that finds the minimal
    set: which deviation alone keeps the printed law stable). *alone*: added to
    paper_minimal, or, for one paper_minimal has, removed from it. *removed*: taken out of
    ``proposed``.
    """
    runs = {}
    for plant, ov in PLANTS.items():
        runs[f"dev:{plant}:paper_minimal"] = variant(base, {**ov, **PAPER_MINIMAL}, name="paper_minimal")
        runs[f"dev:{plant}:proposed"] = variant(base, ov, name="proposed")
        for d in DEVIATIONS:
            alone = _removal(d) if d.minimal else d.overrides
            runs[f"dev:{plant}:literal:{d.name}"] = variant(base, {**ov, **PAPER_LITERAL, **d.overrides},
                                                            name=d.name)
            runs[f"dev:{plant}:alone:{d.name}"] = variant(base, {**ov, **PAPER_MINIMAL, **alone}, name=d.name)
            runs[f"dev:{plant}:removed:{d.name}"] = variant(base, {**ov, **_removal(d)}, name=d.name)
    return runs


def deviation_rows(base: Scenario, metrics: dict) -> dict:
    """The deviation table from the metrics of :func:`deviation_runs` (same keys).

    Returns
    -------
    dict
        ``{name: {"parameters", "why", "in_paper_minimal", "alone_means",
        "nominal": {"literal", "alone", "removed"}, "robust": {...}}}``, each effect the
        metrics of one run.
    """
    params = deviation_parameters(base)
    rows = {}
    for d in DEVIATIONS:
        row = {"parameters": params[d.name], "why": d.why, "in_paper_minimal": d.minimal,
               "alone_means": "removed from paper_minimal" if d.minimal else "added to paper_minimal"}
        for plant in PLANTS:
            row[plant] = {e: metrics[f"dev:{plant}:{e}:{d.name}"] for e in ("literal", "alone", "removed")}
        rows[d.name] = row
    return rows


def ablation_runs(base: Scenario) -> dict:
    """Scenarios of the ablation table, keyed ``abl:<plant>:<label>``, and each plant's baseline."""
    runs = {}
    for plant, ov in PLANTS.items():
        for label, change in ABLATIONS.items():
            runs[f"abl:{plant}:{label}"] = variant(base, {**ov, **change}, name=label)
        runs[f"abl:{plant}:baseline"] = variant(base, ov, method="baseline", name="baseline")
    return runs


def baseline_runs(base: Scenario) -> dict:
    """Scenarios of the baseline table, keyed ``base:<label>``."""
    return {f"base:{label}": variant(base, ov, method=ov.get("method", "baseline"), name=label)
            for label, ov in BASELINE_VARIANTS.items()}
