"""Reproduce the paper's results: ``python -m dualarm_sim.reproduce [-o DIR] [--duration 30]``.

Runs three scenarios on the paper's set-up (``config/scenarios/paper.yaml``):

- ``paper_literal``: everything as printed: sgn(s), the fuzzy input x_i (a position),
  adaptation always on, and the internal-force law (23) on the wrench the F/T sensor
  measured one period earlier, K_I = 5. It diverges; that is a finding, reported.
- ``proposed``: the paper's controller with the published gains, made to work by the
  documented choices of the scenario file (docs/reproduction.md, "Choices the paper leaves open").
- ``baseline``: the comparison method (adaptive position control without friction
  compensation, :class:`~dualarm_sim.controller.AdaptivePositionController`).

It also sweeps K_I for the paper-literal internal-force law, to show the stable range
0 <= K_I < 1 derived in :mod:`dualarm_sim.controller`. ``--study robustness`` adds the
3 kg object / 2 kg model / 5x friction study and its ablation table.

Writes ``summary.json``, ``summary.md`` and the paper's Figs. 3-6 as PNG files to DIR
(default ``out/reproduce``), prints the table and, last, the directory; exits 0 even when
paper-literal diverges.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import cli
from .errors import DualarmError, SimulationDiverged
from .metrics import summarize_result
from .params import Scenario, load_scenario
from .simulate import simulate

PAPER_CLAIMS = {
    "proposed": {"mse": [0.58e-7, 0.05e-7], "settling_time_s": [0.9, 0.8],
                 "internal_force_error": "fluctuates regularly within a small range (Figs. 5-6)"},
    "baseline": {"mse": [17.96e-6, 11.47e-6], "settling_time_s": [1.1, 1.2]},
    "source": "Zhu et al. 2023, sec. 4 and Figs. 3-6",
}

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

#: Ablations of the proposed controller under ROBUST_PLANT: which term makes the difference.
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


def variant(base: Scenario, overrides: dict, method: str | None = None, name: str | None = None) -> Scenario:
    sc = base.with_overrides(overrides)
    return sc.replace(method=method or sc.method, name=name or sc.name)


def run_one(sc: Scenario) -> tuple[dict, dict | None]:
    """Simulate; return (metrics, arrays for the figures). Divergence is a result."""
    from .figures import result_arrays

    try:
        res = simulate(sc)
    except SimulationDiverged as err:
        res = err.result
    return summarize_result(res), (result_arrays(res) if res.t.size else None)


def _run_all(scenarios: dict, jobs: int) -> dict:
    if jobs <= 1:
        return {k: run_one(sc) for k, sc in scenarios.items()}
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {k: pool.submit(run_one, sc) for k, sc in scenarios.items()}
        return {k: f.result() for k, f in futures.items()}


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


def markdown(summary: dict) -> str:
    sc = summary["scenarios"]
    claims = summary["paper_claims"]
    lines = ["# Reproduction of Zhu et al. (2023), sec. 4", "",
             f"Scenario file: `{summary['scenario_file']}`, duration {summary['duration_s']:g} s, "
             f"control period {summary['dt_s'] * 1e3:g} ms.", "",
             "| figure of merit | paper claim (proposed) | paper_literal | proposed | baseline | "
             "paper claim (baseline) |",
             "|---|---|---|---|---|---|"]
    rows = [("MSE x1, x2 at t = 1, 4, ..., 28 s (m^2)", "mse"),
            ("settling time x1, x2 (s)", "settling_time_s"),
            ("RMSE x1, x2 after 1 s (m)", "rmse_m"),
            ("internal-force error RMS after 1 s (N)", "internal_force_error_rms_N"),
            ("internal-force error max after 1 s (N)", "internal_force_error_max_N"),
            ("chattering, mean abs(d tau) per step (N*m)", "chattering_Nm"),
            ("effort, RMS torque (N*m)", "effort_rms_Nm"),
            ("diverged", "diverged"),
            ("diverged at (s)", "diverged_at_s"),
            ("wall time (s)", "wall_time_s")]
    for label, key in rows:
        lines.append(f"| {label} | {_fmt(claims['proposed'].get(key))} | "
                     f"{_fmt(sc['paper_literal'].get(key))} | {_fmt(sc['proposed'].get(key))} | "
                     f"{_fmt(sc['baseline'].get(key))} | {_fmt(claims['baseline'].get(key))} |")
    if sc["paper_literal"].get("cause"):
        lines += ["", f"paper_literal stopped: {sc['paper_literal']['cause']}"]
    ki = summary.get("internal_force_gain_study")
    if ki:
        lines += ["", "## The paper's internal-force law (23) with a one-period-old wrench", "",
                  "Theory: e(k) = -K_I e(k-1) + ..., stable iff 0 <= K_I < 1; steady error "
                  "F_Im / (1 + K_I).", "",
                  "| K_I | diverged | diverged at (s) | internal-force error RMS (N) |", "|---|---|---|---|"]
        for k_i, m in ki.items():
            lines.append(f"| {k_i} | {_fmt(m['diverged'])} | {_fmt(m['diverged_at_s'])} | "
                         f"{_fmt(m['internal_force_error_rms_N'])} |")
    rob = summary.get("robustness")
    if rob:
        lines += ["", "## Robustness: object 3 kg (model 2 kg), friction 5x", "",
                  "| variant | MSE x1, x2 (m^2) | settling (s) | F_I error RMS (N) | diverged |",
                  "|---|---|---|---|---|"]
        for name, m in rob.items():
            lines.append(f"| {name} | {_fmt(m['mse'])} | {_fmt(m['settling_time_s'])} | "
                         f"{_fmt(m['internal_force_error_rms_N'])} | {_fmt(m['diverged'])} |")
        lines.append(f"| paper claim (nominal plant) | {_fmt(claims['proposed']['mse'])} | "
                     f"{_fmt(claims['proposed']['settling_time_s'])} | - | - |")
    return "\n".join(lines) + "\n"


#: The examples at the end of ``--help``.
EXAMPLES = [
    "python -m dualarm_sim.reproduce",
    "python -m dualarm_sim.reproduce --duration 30 --study robustness --jobs 2",
    "python -m dualarm_sim.reproduce --duration 10 -o /tmp/repro --animate   # and animation.gif",
]


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m dualarm_sim.reproduce``."""
    ap = cli.parser("python -m dualarm_sim.reproduce",
                    "Reproduce the paper's results (Zhu et al. 2023, sec. 4): the paper-literal, proposed "
                    "and baseline runs, a K_I sweep, summary tables and Figs. 3-6.", EXAMPLES)
    cli.add_output(ap, "reproduce", help="directory for summary.json, summary.md and the figures")
    ap.add_argument("--out", dest="output", type=Path, help=argparse.SUPPRESS)   # deprecated alias
    ap.add_argument("--duration", type=float, default=30.0, metavar="S", help="simulated seconds per run")
    cli.add_scenario(ap)
    ap.add_argument("--study", action="append", default=[], choices=["robustness"],
                    help="an extra study to run (repeatable; default: none)")
    ap.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel processes")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument("--animate", nargs="?", const="animation.gif", default=None, metavar="FILE",
                    help="also animate the proposed controller and the baseline side by side (.gif, or .mp4 "
                         "where ffmpeg is installed), FILE relative to the output directory (default when given "
                         "without FILE: animation.gif)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not args.duration > 0.0:
        ap.error(f"--duration = {args.duration:g} s is out of range: allowed > 0 s")
    if args.jobs < 1:
        ap.error(f"--jobs = {args.jobs} is out of range: allowed >= 1")
    try:
        return _reproduce(args)
    except DualarmError as err:         # a bad scenario: one line, no traceback
        print(f"reproduce: {err}", file=sys.stderr)
        return 2


def animate_runs(proposed: Scenario, baseline: Scenario, path, source: str) -> dict:
    """The proposed controller and the baseline side by side (:mod:`dualarm_sim.animation`),
    simulated again here (the study's runs return metrics and arrays, not states)."""
    from .animation import animate, frame_indices, scenes_of_result
    from .model import MultiArmSystem
    from .scene import object_box
    from .simulate import simulate

    panels = []
    for title, sc in (("proposed (fuzzy SMC)", proposed), ("baseline", baseline)):
        res = simulate(sc)
        idx = frame_indices(res.t.size, sc.sim.dt)
        panels.append((title, scenes_of_result(res, MultiArmSystem.from_scenario(sc), idx)))
    n = min(len(p[1]) for p in panels)  # a run that diverged stops early
    panels = [(title, scenes[:n]) for title, scenes in panels]
    c = proposed.controller
    caption = (f"scenario {source}; Λ = {c.lambda_:g}, k_d = {c.k_d:g}, w = {c.w:g}, K_I = {c.K_I:g}, "
               f"Γ = {c.gamma:g}; clock: offline simulation, dt {proposed.sim.dt * 1e3:g} ms")
    return animate(panels, object_box(proposed), path, path=res.x_d[::20], suptitle=caption)


def _reproduce(args: argparse.Namespace) -> int:
    base = load_scenario(args.scenario).with_overrides({"sim.duration": args.duration})
    runs = {
        "paper_literal": variant(base, PAPER_LITERAL, name="paper_literal"),
        "proposed": variant(base, {}, name="proposed"),
        "baseline": variant(base, {}, method="baseline", name="baseline"),
    }
    for k_i in (0.5, 0.9, 1.1, 5.0):
        runs[f"ki:{k_i:g}"] = variant(base, {"controller.internal_force": "paper",
                                             "controller.K_I": k_i}, name=f"K_I={k_i:g}")
    if "robustness" in args.study:
        for label, ov in ABLATIONS.items():
            runs[f"rob:{label}"] = variant(base, {**ROBUST_PLANT, **ov}, name=label)
        runs["rob:baseline"] = variant(base, ROBUST_PLANT, method="baseline", name="baseline")

    results = _run_all(runs, args.jobs)
    summary = {
        "scenarios": {k: results[k][0] for k in ("paper_literal", "proposed", "baseline")},
        "paper_claims": PAPER_CLAIMS,
        "internal_force_gain_study": {k.split(":")[1]: v[0] for k, v in results.items()
                                      if k.startswith("ki:")},
        "scenario_file": str(args.scenario),
        "duration_s": args.duration,
        "dt_s": base.sim.dt,
        "choices": {"paper_literal": PAPER_LITERAL},
    }
    if "robustness" in args.study:
        summary["robustness"] = {k.split(":", 1)[1]: v[0] for k, v in results.items()
                                 if k.startswith("rob:")}
        summary["choices"]["robust_plant"] = ROBUST_PLANT
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    md = markdown(summary)
    (out / "summary.md").write_text(md)
    if not args.no_figures:
        from .figures import figure_info, paper_figures

        figs = {k: results[k][1] for k in ("proposed", "baseline") if results[k][1] is not None}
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
