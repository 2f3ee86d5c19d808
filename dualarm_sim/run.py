"""One offline closed-loop run: ``python -m dualarm_sim.run [--scenario S] [--set NAME=VALUE ...] [-o DIR]``.

The library's counterpart of ``python -m dualarm_ros.run_all``, without ROS: it simulates
the scenario (:func:`~dualarm_sim.simulation.simulator.simulate`), prints the figures of merit, and
writes the run directory of :mod:`dualarm_sim.analysis.runfile` (``result.npz``, ``summary.json``)
and the paper's Figs. 3-6 to DIR (default ``out/sim``). A run that diverges is a result:
it is saved up to the stop, the cause is printed and the exit code is 0. A bad scenario or
override is one line per error and exit 2.

``python -m dualarm_ros.analyze out/sim out/run_all BAG ... -o DIR`` puts such runs beside
live ones.
"""

from __future__ import annotations

import sys

from dualarm_sim import cli
from dualarm_sim.errors import DualarmError

#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-sim                                  # out/sim/<date>_<time>, out/sim/latest",
    "dualarm-sim --set controller.K_I=2.0 --duration 10 -o out/sim_ki2",
    "dualarm-analyze out/sim/latest out/sim_ki2 -o out/compare   # side by side",
]


def build_parser():
    """The command line of ``python -m dualarm_sim.run``."""
    ap = cli.scenario_parser("dualarm-sim",
                             "Simulate one scenario closed loop, offline (no ROS): print its figures of merit and "
                             "save the run (result.npz, summary.json) and Figs. 3-6 (one internal-force figure per "
                             "arm).", EXAMPLES, ("sim", "directory for result.npz, summary.json and the figures"),
                             (None, "simulated seconds (default: the scenario's sim.duration)"))
    cli.add_overrides(ap)
    ap.add_argument("--no-figures", action="store_true", help="do not draw Figs. 3-6")
    return ap


@cli.command
def main(argv=None) -> int:
    from dualarm_sim.analysis.metrics import figure_text, summarize_result
    from dualarm_sim.analysis.runfile import save_result
    from dualarm_sim.simulation.simulator import run_scenario

    ap = build_parser()
    args = ap.parse_args(argv)
    sc = cli.chosen_scenario("run", args, {} if args.duration is None else {"sim.duration": args.duration})
    if sc is None:
        return 2
    cli.output_dir(ap, args)
    try:
        res = run_scenario(sc)
    except DualarmError as err:  # e.g. an initial state out of reach
        print(f"run: {err}", file=sys.stderr)
        return 2
    sets = args.set + ([f"sim.duration={args.duration:g}"] if args.duration is not None else [])
    out = save_result(res, args.output, scenario=str(args.scenario), overrides=sets)
    m = summarize_result(res)
    print(f"run: scenario {args.scenario}{'; ' + ', '.join(sets) if sets else ''}: {res.t.size} tick{'s' if res.t.size != 1 else ''}, "
          f"{m['duration_s']:g} s simulated in {res.wall_time:.2f} s")
    if res.diverged:
        print(f"run: diverged at t = {res.diverged_at:.4f} s: {res.cause}")
    else:
        for label, keys, units in (("MSE x1, x2", ("mse",), "m^2"), ("settling x1, x2", ("settling_time_s",), "s"),
                                   ("F_I error RMS/max", ("internal_force_error_rms_N", "internal_force_error_max_N"),
                                    "N")):
            print(f"  {label:17s} {figure_text(m, keys, units)}")
    if "constraint_violation_max_m" in m:  # soft grasps (MuJoCo): how far they gave
        print(f"  grasp violation   max {m['constraint_violation_max_m']:.3g} m, "
              f"at the end {m['constraint_violation_end_m']:.3g} m ({m['engine']})")
    written = ["result.npz", "summary.json"]
    if not args.no_figures and res.t.size:
        from dualarm_sim.drawing.figures import figure_info, paper_figures
        from dualarm_sim.analysis.run_arrays import RunArrays

        written += [p.name for p in paper_figures({sc.name: RunArrays.from_result(res)}, out,
                                                   figure_info(sc, source=str(args.scenario)))]
    print(f"run: wrote {', '.join(written)}")
    print(cli.wrote("run", out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
