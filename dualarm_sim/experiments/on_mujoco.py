"""``python -m dualarm_sim.experiments.on_mujoco``: the scenario's controller closed loop on both engines.

The proposed controller at the scenario's gains (the paper scenario: the published ones)
runs offline on the analytic engine and on MuJoCo at each setting asked for; the table
gives the paper's figures of merit (:mod:`dualarm_sim.analysis.metrics`: MSE at t = 1, 4, ..., 28 s,
settling times, the internal-force error over t >= 1 s) beside the paper's claim, and the
grasps' violation on MuJoCo. Nothing is tuned: the controller keeps its model (the
scenario's), the engine its settings.
"""

from __future__ import annotations

import importlib.util
import sys

from dualarm_sim import cli
from dualarm_sim.errors import DualarmError
from dualarm_sim.analysis.metrics import absent_note
from dualarm_sim.params.scenario import load_scenario
from dualarm_sim.model.plant import MUJOCO_MISSING
from dualarm_sim import json_text

EXAMPLES = ["python -m dualarm_sim.experiments.on_mujoco -o out/on_mujoco            # the table of docs/mujoco.md",
            "python -m dualarm_sim.experiments.on_mujoco --duration 5 --settings 0.0002:0.002:hard:RK4"]

#: timestep (s) : solref time constant (s) : solimp (crosscheck.SOLIMP) : integrator.
SETTINGS = ["0.0002:0.002:hard:RK4", "0.0002:0.02:default:RK4", "0.001:0.002:hard:implicitfast",
            "0.001:0.02:default:implicitfast"]
PAPER_CLAIM = {"mse": [0.58e-7, 0.05e-7], "settling_time_s": [0.9, 0.8]}


def run(sc, setting: str | None, duration: float) -> dict:
    """One closed-loop run: figures of merit, and the engine's (violation, wall time)."""
    from dualarm_sim.experiments.crosscheck import mujoco_scenario
    from dualarm_sim.analysis.metrics import summarize_result
    from dualarm_sim.simulation.simulator import run_scenario

    if setting:
        h, tc, imp, integ = setting.split(":")
        sc = mujoco_scenario(sc, float(h), float(tc), imp, integ)
    res = run_scenario(sc, duration=duration)
    out = {"constraint_violation_max_m": 0.0, **summarize_result(res)}
    out["engine"] = f"mujoco {setting}" if setting else "analytic"
    return out


def table(rows) -> str:
    def f(v):
        return "-" if v is None else f"{v:.3g}"
    lines = ["| engine (timestep:solref:solimp:integrator) | MSE x1 (m^2) | MSE x2 (m^2) | settling x1, x2 (s) "
             "| e_FI rms, max (N) | grasp violation max (m) | wall (s) |", "|---|---|---|---|---|---|---|"]
    lines.append(f"| paper's claim | {PAPER_CLAIM['mse'][0]:.2g} | {PAPER_CLAIM['mse'][1]:.2g} | 0.9, 0.8 | "
                 "\"small\" | | |")
    for r in rows:
        st = r["settling_time_s"]
        lines.append(f"| {r['engine']}{' (diverged at %.3f s)' % r['diverged_at_s'] if r['diverged'] else ''} "
                     f"| {f(r['mse'][0])} | {f(r['mse'][1])} | {f(st[0])}, {f(st[1])} "
                     f"| {f(r['internal_force_error_rms_N'])}, {f(r['internal_force_error_max_N'])} "
                     f"| {f(r['constraint_violation_max_m'])} | {r['wall_time_s']:.1f} |")
    return "\n".join(lines)


@cli.command
def main(argv=None) -> int:
    ap = cli.scenario_parser("python -m dualarm_sim.experiments.on_mujoco", "The scenario's controller closed loop "
                             "on the analytic engine and on MuJoCo: the paper's figures of merit side by side.",
                             EXAMPLES, ("on_mujoco", "directory for on_mujoco.md and on_mujoco.json"),
                             (30.0, "simulated seconds of each run"))
    ap.add_argument("--settings", nargs="+", default=SETTINGS, metavar="H:SOLREF:SOLIMP:INTEGRATOR")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        cli.output_dir(ap, args)
        rows = []
        settings = args.settings
        if importlib.util.find_spec("mujoco") is None:  # the analytic row still runs, and is written
            print(f"on_mujoco: {MUJOCO_MISSING}; the analytic engine alone", file=sys.stderr, flush=True)
            settings = []
        for s in [None] + settings:
            rows.append(run(sc, s, args.duration))
            print(table(rows).splitlines()[-1], flush=True)
    except DualarmError as err:
        print(f"on_mujoco: {err}", file=sys.stderr)
        return 2
    (args.output / "on_mujoco.json").write_text(json_text.dumps(rows, indent=1))
    note = absent_note(rows, args.duration)  # why a short run's cells are "-"
    text = table(rows) + (f"\n\n{note}" if note else "")
    (args.output / "on_mujoco.md").write_text(text + "\n")
    print(text)
    print(cli.wrote("on_mujoco", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
