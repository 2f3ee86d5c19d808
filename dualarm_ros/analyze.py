"""``python -m dualarm_ros.analyze BAG [-o DIR] [--dt S] [--no-figures] [--no-csv]``: the command.

One bag is analysed by :mod:`dualarm_ros.analysis` (metrics, loop timing, message loss).
Writes (``DIR`` defaults to a new ``out/analyze/<date>_<time>``) ``DIR/summary.json``, ``DIR/summary.md``, the paper's Figs. 3-6 (PNG,
:func:`dualarm_sim.drawing.figures.paper_figures`) and one CSV per topic (``DIR/csv/``).

Several runs (bags, offline runs of ``python -m dualarm_sim.run``, ``run_all --output``
directories, in any mix) are compared instead: :mod:`dualarm_ros.compare`.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from dualarm_sim.cli import command, output_dir, wrote
from dualarm_sim.analysis.metrics import figure_text

from .analysis import analyze, format_change, format_value, markdown, write_csvs
from .compare import compare, kind_of
from dualarm_sim import json_text


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m dualarm_ros.analyze``."""
    from dualarm_sim.cli import add_output, add_scenario, parser

    ap = parser("dualarm-analyze", __doc__.split("\n")[0],
                ["dualarm-analyze out/bag                  # out/analyze/<date>_<time>, out/analyze/latest",
                 "dualarm-analyze out/bag --animate        # also run.gif",
                 "dualarm-analyze out/bag_a out/bag_b -o out/compare   # a column per run",
                 "dualarm-analyze out/bag out/sim/latest out/run_all/latest -o out/compare   # bag, offline, live"])
    ap.add_argument("bag", type=Path, nargs="+", metavar="RUN",
                    help="a bag (a directory with metadata.yaml and .mcap files, or one .mcap file); several, or "
                         "an offline run (python -m "
                         "dualarm_sim.run's directory) or run_all --output directory: compared, a column per "
                         "run and the figures overlaid (dualarm_ros.compare)")
    add_output(ap, "analyze")
    ap.add_argument("--dt", type=float, default=None, metavar="S",
                    help="control period of the run (s), overriding the one found in the bag "
                         "(default: the spacing of the /joint_states stamps)")
    ap.add_argument("--no-figures", action="store_true", help="do not draw the paper's figures")
    ap.add_argument("--no-csv", action="store_true", help="do not write one CSV per topic")
    ap.add_argument("--animate", nargs="?", const="run.gif", default=None, metavar="FILE",
                    help="also write an animation of the run (arms, object, forces, reference; .gif, or .mp4 "
                         "where ffmpeg is installed), FILE relative to the output directory (default when "
                         "given without FILE: run.gif)")
    add_scenario(ap, help="the geometry to animate when the bag has no /plant parameters on /parameter_events")
    return ap


@command
def main(argv=None) -> int:
    """Analyse or compare; 2 (one line on stderr) for a run that cannot be read: a bad bag
    (:class:`~dualarm_sim.recordings.errors.BagError`), recorded parameters that form no
    scenario, an output that cannot be written."""
    from dualarm_sim.errors import DualarmError

    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return _main(ap, args)
    except (DualarmError, OSError) as err:
        print(f"analyze: {err}", file=sys.stderr)
        return 2


def _not_a_run(path: Path) -> str:
    if not path.exists():
        return f"{path}: no such path"
    return (f"{path}: neither a bag (a directory with metadata.yaml and .mcap files, or one .mcap file) nor the "
            "outputs of python -m dualarm_sim.run or run_all --output (summary.json with result.npz or run.npz)")


def _main(ap, args) -> int:
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0):
        print(f"analyze: --dt = {args.dt!r}: allowed a control period > 0 s", file=sys.stderr)
        return 2
    for bag in args.bag:
        if kind_of(bag) is None:
            print(f"analyze: {_not_a_run(bag)}", file=sys.stderr)
            return 2
    output_dir(ap, args)
    if len(args.bag) > 1 or kind_of(args.bag[0]) != "bag":

        if args.animate:
            print("analyze: --animate takes one bag", file=sys.stderr)
            return 2
        result = compare(args.bag, args.output, args.dt, figures=not args.no_figures)
        print(result["text"])
        print(f"analyze: compared {len(args.bag)} runs; wrote {', '.join(result['written'])}")
        print(wrote("analyze", args.output))
        return 0
    args.bag = args.bag[0]
    summary, arr, rec = analyze(args.bag, args.dt)
    if rec.bag.note:
        print(f"analyze: {rec.bag.note}", file=sys.stderr)
    out = args.output
    (out / "summary.json").write_text(json_text.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(markdown(summary))
    written = ["summary.json", "summary.md"]
    if not args.no_figures and arr.size:
        from dualarm_sim.drawing.figures import paper_figures

        from .captions import caption_info, scenario_of
        from .compare import run_label

        info = caption_info([(run_label(rec), *scenario_of(args.bag, "bag", rec), f"{rec.clock()} clock (recorded)")])
        written += [p.name for p in paper_figures({"recorded": arr}, out, info)]
    if not args.no_csv:
        written += [f"csv/{p.name}" for p in write_csvs(rec, out / "csv")]
    if args.animate and arr.size:
        from .animate import animate_bag

        try:
            anim = animate_bag(rec, arr, summary["dt_s"], out / args.animate, args.scenario)
        except (ValueError, OSError) as err:
            print(f"analyze: --animate: {err}", file=sys.stderr)
            return 2
        written.append(Path(anim["path"]).name)
        print(f"analyze: animation {anim['path']}: {anim['frames']} frames, {anim['bytes'] / 1e6:.1f} MB, "
              f"made in {anim['seconds']:.1f} s (scenario {anim['scenario']})")
    print(f"analyze: {summary['ticks']} ticks, dt {summary['dt_s'] * 1e3:g} ms (from {summary['dt_source']}); "
          f"mse {figure_text(summary, ['mse'], 'm^2')}")
    changes = summary["parameter_changes"]
    print(f"analyze: {len(changes)} parameter change{'s' if len(changes) != 1 else ''}"
          + (":" if changes else ""))
    for c in changes:
        print(f"  {format_change(c)}")
    print(f"analyze: wrote {', '.join(written[:6])}{' ...' if len(written) > 6 else ''}")
    print(wrote("analyze", out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
