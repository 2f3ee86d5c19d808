"""Reproduce the paper's results: ``python -m dualarm_sim.reproduce [-o DIR] [--duration 30]``.

Runs the paper's set-up (``config/scenarios/paper.yaml``) with four controllers, beside the
paper's claims (the variants are defined in :mod:`dualarm_sim.experiments.deviations`):

- ``paper_literal``: everything as printed: sgn(s), the fuzzy input x_i (a position),
  adaptation always on, and the internal-force law (23) on the wrench the F/T sensor
  measured one period earlier, K_I = 5. It diverges; that is a finding, reported.
- ``paper_minimal``: the printed law with only the changes it needs to run stably at
  1 kHz with a sampled wrench (law (23) on the current internal force), published gains.
- ``proposed``: ours: the published gains with every documented deviation of the
  scenario file (docs/reproduction.md, "Choices the paper leaves open").
- ``baseline``: the comparison method (adaptive position control without friction
  compensation, :class:`~dualarm_sim.control.controllers.AdaptivePositionController`).

Beside ``proposed``, the column ``proposed_mujoco`` ("proposed on MuJoCo") is the same
controller at the same gains on MuJoCo (``plant.engine: mujoco`` at the ``plant.*``
defaults, docs/mujoco.md): the controller keeps its model, the engine is not ours. Without
MuJoCo installed the column holds the line naming the extra to install.

It also runs the deviation table (each deviation of ``proposed`` alone, added to
paper_minimal, and removed from ``proposed``, on the nominal and the robust plant), the
baseline table (readings of ref. [29] closer to the paper's set-up) and a sweep of K_I for
the paper-literal internal-force law, which shows the stable range 0 <= K_I < 1 derived in
:mod:`dualarm_sim.control.controllers`. ``--study ablations`` adds the ablation table on both
plants (the robust one: 3 kg object, 2 kg model, 5x friction).

Writes ``summary.json``, ``summary.md`` and the paper's Figs. 3-6 as PNG files to DIR
(default: a new ``out/reproduce/<date>_<time>``, :func:`dualarm_sim.cli.output_dir`), prints the tables and, last, the directory; exits 0 even when
paper-literal diverges.
"""

from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from dualarm_sim import cli
from dualarm_sim.experiments.deviations import (ABLATIONS, BASELINE_VARIANTS, DEVIATIONS, PAPER_LITERAL, PAPER_MINIMAL,  # noqa: F401
                         ROBUST_PLANT, ablation_runs, baseline_runs, deviation_rows, deviation_runs,
                         variant)
from dualarm_sim.model.engines import engine_error
from dualarm_sim.errors import DualarmError
from dualarm_sim.analysis.metrics import PAPER_INSTANTS, absent_note, mse_at_instants, summarize_result
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.analysis.run_arrays import RunArrays
from dualarm_sim.simulation.simulator import run_scenario
from dualarm_sim import json_text

PAPER_CLAIMS = {
    "proposed": {"mse": [0.58e-7, 0.05e-7], "settling_time_s": [0.9, 0.8],
                 "internal_force_error": "fluctuates regularly within a small range (Figs. 5-6)"},
    "baseline": {"mse": [17.96e-6, 11.47e-6], "settling_time_s": [1.1, 1.2]},
    "source": "Zhu et al. 2023, sec. 4 and Figs. 3-6",
}

#: The main table's columns, left to right: claims and controllers.
COLUMNS = ("paper_claim_proposed", "paper_literal", "paper_minimal", "proposed", "proposed_mujoco", "baseline",
           "paper_claim_baseline")
#: The controllers of the main table (the ``scenarios`` of summary.json).
MAIN = ("paper_literal", "paper_minimal", "proposed", "proposed_mujoco", "baseline")
#: The runs Figs. 3-6 draw and their legend labels, first the one whose internal force the zoom shows.
FIGURE_RUNS = {"proposed": "proposed (ours)", "paper_minimal": "paper_minimal (the printed law)",
               "baseline": "baseline"}


def run_one(sc: Scenario, arrays: bool = True) -> tuple[dict, RunArrays | None]:
    """Simulate; return (metrics, arrays for the figures or None). Divergence is a result.

    Beside :func:`~dualarm_sim.analysis.metrics.summarize_result`, the metrics split the paper's MSE:
    ``error_at_1s_m``, abs(e) at its first instant t = 1 s, and ``mse_after_1s``, the MSE
    over the other instants t = 4, ..., 28 s.
    """
    res = run_scenario(sc)
    m = summarize_result(res)
    ok = not res.diverged and res.t.size
    e1 = mse_at_instants(res.t, res.e, PAPER_INSTANTS[:1]) if ok else [math.nan] * 2
    after = mse_at_instants(res.t, res.e, PAPER_INSTANTS[1:]) if ok else [math.nan] * 2
    m["error_at_1s_m"] = [math.sqrt(v) if math.isfinite(v) else None for v in e1]
    m["mse_after_1s"] = [v if math.isfinite(v) else None for v in after]   # a short run has none
    return m, (RunArrays.from_result(res) if arrays and res.t.size else None)


def mujoco_settings(sc: Scenario) -> str:
    """The MuJoCo settings of the column, in words."""
    p = sc.plant
    return (f"the proposed controller at the same gains, plant MuJoCo ({p.integrator} at {p.timestep * 1e3:g} ms, "
            f"grasps solref {p.solref_timeconst:g} s, solimp d {p.solimp[0]:g}; docs/mujoco.md), its model unchanged")


def _run_all(scenarios: dict, jobs: int, arrays=()) -> dict:
    """Run every scenario once: keys whose scenarios are equal (names aside) share one run.
    Only the keys in ``arrays`` keep their arrays."""
    unique: dict = {}
    same = {k: unique.setdefault(sc.replace(name=""), k) for k, sc in scenarios.items()}
    todo = {k: scenarios[k] for k in dict.fromkeys(same.values())}
    want = {same[k] for k in arrays}
    if jobs <= 1:
        done = {k: run_one(sc, k in want) for k, sc in todo.items()}
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {k: pool.submit(run_one, sc, k in want) for k, sc in todo.items()}
            done = {k: f.result() for k, f in futures.items()}
    return {k: done[same[k]] for k in scenarios}


def _fmt(v, spec="{:.3g}"):
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x, spec) for x in v)
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return spec.format(v)
    return str(v)


def _cell(m: dict) -> str:
    """One run in a cell: MSE x1, x2 and the internal-force error, or when it diverged."""
    if m["diverged"]:
        return f"diverges at {m['diverged_at_s'] * 1e3:.0f} ms"
    return f"{_fmt(m['mse'], '{:.2g}')}; {_fmt(m['internal_force_error_rms_N'], '{:.2g}')} N"


#: The main table's rows: label and metric key.
MAIN_ROWS = (("MSE x1, x2 at t = 1, 4, ..., 28 s (m^2)", "mse"),
             ("abs(e) x1, x2 at t = 1 s (m)", "error_at_1s_m"),
             ("MSE x1, x2 at t = 4, ..., 28 s (m^2)", "mse_after_1s"),
             ("settling time x1, x2 (s)", "settling_time_s"),
             ("RMSE x1, x2 after 1 s (m)", "rmse_m"),
             ("internal-force error RMS after 1 s (N)", "internal_force_error_rms_N"),
             ("internal-force error max after 1 s (N)", "internal_force_error_max_N"),
             ("chattering, mean abs(d tau) per step (N*m)", "chattering_Nm"),
             ("effort, RMS torque (N*m)", "effort_rms_Nm"),
             ("grasp constraint violation max (m)", "constraint_violation_max_m"),
             ("diverged", "diverged"),
             ("diverged at (s)", "diverged_at_s"),
             ("wall time (s)", "wall_time_s"))


def main_table(summary: dict) -> list[str]:
    """The main table: the paper's claims beside the four controllers, published gains."""
    sc, claims = summary["scenarios"], summary["paper_claims"]
    lines = ["| figure of merit | paper claim (proposed) | paper_literal | paper_minimal | proposed | "
             "proposed on MuJoCo | baseline | paper claim (baseline) |", "|---|---|---|---|---|---|---|---|"]
    for label, key in MAIN_ROWS:
        cells = [_fmt(claims["proposed"].get(key))] + [_fmt(sc[n].get(key)) for n in MAIN]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {_fmt(claims['baseline'].get(key))} |")
    return lines


def deviation_table(rows: dict) -> list[str]:
    """The deviation table: each cell MSE x1, x2; internal-force error RMS."""
    lines = ["| deviation (paper_literal -> proposed) | in paper_minimal | added to paper_literal, nominal | "
             "effect alone, nominal | removed from proposed, nominal | effect alone, robust | "
             "removed from proposed, robust |", "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        params = ", ".join(f"{k.split('.', 1)[1]}: {a} -> {b}" for k, (a, b) in r["parameters"].items())
        lit = r["nominal"]["literal"]
        lines.append(f"| {name} ({params}) | {_fmt(r['in_paper_minimal'])} | "
                     f"{_cell(lit) if lit['diverged'] else 'stable'} | "
                     + " | ".join(_cell(r[p][e]) for p in ("nominal", "robust") for e in ("alone", "removed"))
                     + " |")
    return lines


def markdown(summary: dict) -> str:
    sc = summary["scenarios"]
    claims = summary["paper_claims"]
    lines = ["# Reproduction of Zhu et al. (2023), sec. 4", "",
             f"Scenario file: `{summary['scenario_file']}`, duration {summary['duration_s']:g} s, "
             f"control period {summary['dt_s'] * 1e3:g} ms; every column uses the published gains.", "",
             *main_table(summary)]
    note = absent_note([sc[n] for n in MAIN], summary["duration_s"])  # why a short run's cells are "-"
    if note:
        lines += ["", note]
    if sc["paper_literal"].get("cause"):
        lines += ["", f"paper_literal stopped: {sc['paper_literal']['cause']}"]
    lines += ["", "proposed on MuJoCo: " + sc["proposed_mujoco"].get("unavailable", summary["mujoco_settings"])]
    lines += ["", "paper_minimal = paper_literal + "
              + ", ".join(f"`{k} = {v}`" for k, v in summary["choices"]["paper_minimal"].items()
                          if PAPER_LITERAL.get(k) != v)]
    dev = summary.get("deviations")
    if dev:
        lines += ["", "## Deviations of proposed from the printed law", "",
                  "Each cell: MSE x1, x2 (m^2); internal-force error RMS after 1 s. *Effect alone*: "
                  "added to paper_minimal, or, for a deviation paper_minimal has, removed from it. "
                  "Robust plant: object 3 kg (model 2 kg), friction 5x.", "",
                  *deviation_table(dev), "",
                  "| reference run | nominal | robust |", "|---|---|---|"]
        for name in ("paper_minimal", "proposed"):
            ref = summary["deviation_references"][name]
            lines.append(f"| {name} | {_cell(ref['nominal'])} | {_cell(ref['robust'])} |")
    ki = summary.get("internal_force_gain_study")
    if ki:
        lines += ["", "## The paper's internal-force law (23) with a one-period-old wrench", "",
                  "Theory: e(k) = -K_I e(k-1) + ..., stable iff 0 <= K_I < 1; steady error "
                  "F_Im / (1 + K_I).", "",
                  "| K_I | diverged | diverged at (s) | internal-force error RMS (N) |", "|---|---|---|---|"]
        for k_i, m in ki.items():
            lines.append(f"| {k_i} | {_fmt(m['diverged'])} | {_fmt(m['diverged_at_s'])} | "
                         f"{_fmt(m['internal_force_error_rms_N'])} |")
    base = summary.get("baseline_study")
    if base:
        lines += ["", "## The comparison method (ref. [29]): readings closer to the paper's set-up", "",
                  "| variant (nominal plant) | MSE x1, x2 (m^2) | abs(e) at t = 1 s (m) | "
                  "MSE at t = 4, ..., 28 s | settling (s) |", "|---|---|---|---|---|"]
        for name, m in base.items():
            lines.append(f"| {name} | {_fmt(m['mse'])} | {_fmt(m['error_at_1s_m'])} | "
                         f"{_fmt(m['mse_after_1s'])} | {_fmt(m['settling_time_s'])} |")
        lines.append(f"| paper claim (baseline) | {_fmt(claims['baseline']['mse'])} | - | - | "
                     f"{_fmt(claims['baseline']['settling_time_s'])} |")
    abl = summary.get("ablations")
    if abl:
        lines += ["", "## Ablations of proposed, nominal and robust plant", "",
                  "Each cell: MSE x1, x2 (m^2); internal-force error RMS after 1 s.", "",
                  "| variant | nominal | robust |", "|---|---|---|"]
        for name in abl["nominal"]:
            lines.append(f"| {name} | {_cell(abl['nominal'][name])} | {_cell(abl['robust'][name])} |")
        lines.append(f"| paper claim (nominal plant) | {_fmt(claims['proposed']['mse'])} | - |")
    return "\n".join(lines) + "\n"


#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-reproduce                        # out/reproduce/<date>_<time>, out/reproduce/latest",
    "dualarm-reproduce --duration 30 --study ablations --jobs 2",
    "dualarm-reproduce --duration 10 -o /tmp/repro --animate   # and animation.gif",
]


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m dualarm_sim.reproduce``."""
    ap = cli.scenario_parser("dualarm-reproduce",
                             "Reproduce the paper's results (Zhu et al. 2023, sec. 4): the paper_literal, "
                             "paper_minimal, proposed and baseline runs, the deviation table, the baseline table, "
                             "a K_I sweep and Figs. 3-6.", EXAMPLES,
                             ("reproduce", "directory for summary.json, summary.md and the figures"),
                             (30.0, "simulated seconds per run"))
    ap.add_argument("--study", action="append", default=[], choices=["ablations"],
                    help="an extra study to run (repeatable; default: none): ablations = the ablation "
                         "table on the nominal and the robust plant (dualarm-study runs studies of many runs)")
    ap.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel processes")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument("--animate", nargs="?", const="animation.gif", default=None, metavar="FILE",
                    help="also animate the proposed controller and the baseline side by side (.gif, or .mp4 "
                         "where ffmpeg is installed), FILE relative to the output directory (default when given "
                         "without FILE: animation.gif)")
    return ap


@cli.command
def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs = {args.jobs} is out of range: allowed >= 1")
    base = cli.chosen_scenario("reproduce", args, {"sim.duration": args.duration})
    if base is None:                    # a bad scenario: one line, no traceback, no directory
        return 2
    cli.output_dir(ap, args)
    try:
        return _reproduce(args, base)
    except DualarmError as err:         # a bad scenario: one line, no traceback
        print(f"reproduce: {err}", file=sys.stderr)
        return 2


def animate_runs(proposed: Scenario, baseline: Scenario, path, source: str) -> dict:
    """The proposed controller and the baseline side by side (:mod:`dualarm_sim.drawing.animation`),
    simulated again here (the study's runs return metrics and arrays, not states)."""
    from dualarm_sim.drawing.animation import animate, frame_indices, scenes_of_result
    from dualarm_sim.model.chain import MultiArmSystem
    from dualarm_sim.drawing.scene import object_box

    panels = []
    for title, sc in (("proposed (fuzzy SMC)", proposed), ("baseline", baseline)):
        res = run_scenario(sc)
        idx = frame_indices(res.t.size, sc.sim.dt)
        panels.append((title, scenes_of_result(res, MultiArmSystem.from_scenario(sc), idx)))
    n = min(len(p[1]) for p in panels)  # a run that diverged stops early
    panels = [(title, scenes[:n]) for title, scenes in panels]
    c = proposed.controller
    caption = (f"scenario {source}; Λ = {c.lambda_:g}, k_d = {c.k_d:g}, w = {c.w:g}, K_I = {c.K_I:g}, "
               f"Γ = {c.gamma:g}; clock: offline simulation, dt {proposed.sim.dt * 1e3:g} ms")
    return animate(panels, object_box(proposed), path, path=res.x_d[::20], suptitle=caption)


def _reproduce(args: argparse.Namespace, base: Scenario) -> int:
    runs = {
        "paper_literal": variant(base, PAPER_LITERAL, name="paper_literal"),
        "paper_minimal": variant(base, PAPER_MINIMAL, name="paper_minimal"),
        "proposed": variant(base, {}, name="proposed"),
        "baseline": variant(base, {}, method="baseline", name="baseline"),
    }
    on_mujoco = variant(base, {"plant.engine": "mujoco"}, name="proposed_mujoco")
    missing = engine_error(on_mujoco)
    if not missing:  # first: the longest run (a Python loop), begun while the others run
        runs = {"proposed_mujoco": on_mujoco, **runs}
    for k_i in (0.5, 0.9, 1.1, 5.0):
        runs[f"ki:{k_i:g}"] = variant(base, {"controller.internal_force": "paper",
                                             "controller.K_I": k_i}, name=f"K_I={k_i:g}")
    runs.update(deviation_runs(base))
    runs.update(baseline_runs(base))
    if "ablations" in args.study:
        runs.update(ablation_runs(base))

    results = _run_all(runs, args.jobs, arrays=() if args.no_figures else FIGURE_RUNS)
    metrics = {k: v[0] for k, v in results.items()}
    if missing:
        metrics["proposed_mujoco"] = {"unavailable": missing}

    def group(prefix: str) -> dict:
        return {k[len(prefix):]: m for k, m in metrics.items() if k.startswith(prefix)}

    summary = {
        "columns": list(COLUMNS),
        "scenarios": {k: metrics[k] for k in MAIN},
        "paper_claims": PAPER_CLAIMS,
        "deviations": deviation_rows(base, metrics),
        "deviation_references": {name: {plant: metrics[f"dev:{plant}:{name}"] for plant in ("nominal", "robust")}
                                 for name in ("paper_minimal", "proposed")},
        "baseline_study": group("base:"),
        "internal_force_gain_study": group("ki:"),
        "mujoco_settings": mujoco_settings(on_mujoco),
        "scenario_file": str(args.scenario),
        "duration_s": args.duration,
        "dt_s": base.sim.dt,
        "choices": {"paper_literal": PAPER_LITERAL, "paper_minimal": PAPER_MINIMAL,
                    "robust_plant": ROBUST_PLANT, "baseline_variants": BASELINE_VARIANTS},
    }
    if "ablations" in args.study:
        summary["ablations"] = {plant: group(f"abl:{plant}:") for plant in ("nominal", "robust")}
    out = Path(args.output)
    (out / "summary.json").write_text(json_text.dumps(summary, indent=2) + "\n")
    md = markdown(summary)
    (out / "summary.md").write_text(md)
    if not args.no_figures:
        from dualarm_sim.drawing.figures import figure_info, paper_figures

        figs = {label: results[k][1] for k, label in FIGURE_RUNS.items() if results[k][1] is not None}
        paper_figures(figs, out, figure_info(base, "offline simulation", source=str(args.scenario)))
    if args.animate:
        anim = animate_runs(runs["proposed"], runs["baseline"], out / args.animate, str(args.scenario))
        print(f"reproduce: animation {anim['path']}: {anim['frames']} frames, {anim['bytes'] / 1e6:.1f} MB, "
              f"made in {anim['seconds']:.1f} s")
    print(md)
    print(f"wrote summary.json, summary.md{'' if args.no_figures else ' and fig3-6 PNGs'}")
    print(cli.wrote("reproduce", out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
