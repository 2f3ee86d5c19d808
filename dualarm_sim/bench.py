"""Speed of the offline simulation: ``python -m dualarm_sim.bench [-o DIR]``.

Runs the paper scenario (30 s by default) a few times and prints the median wall time,
microseconds per control step (controller plus plant) and the real-time factor. This is
a benchmark that prints figures; no test asserts on speed.

The plant's kernels are compiled with numba when it is installed (``dualarm_sim.jit``;
``DUALARM_JIT=0`` turns that off). A short warm-up run first loads them (or compiles
them, on the first run in a checkout); its wall time is reported as ``warmup_s``, apart
from the timed runs. The figures are written to ``DIR/sim.json`` (default ``out/bench``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from . import cli, jit
from .errors import DualarmError
from .params import load_scenario
from .simulate import simulate


#: The examples at the end of ``--help``.
EXAMPLES = [
    "python -m dualarm_sim.bench",
    "python -m dualarm_sim.bench --duration 5 --repeat 1",
    "python -m dualarm_sim.bench --scenario three_arms -o /tmp/bench",
]


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m dualarm_sim.bench``."""
    ap = cli.parser("python -m dualarm_sim.bench",
                    "Time the offline simulation: wall time, microseconds per control step and the "
                    "real-time factor (median of a few runs, after a warm-up).", EXAMPLES)
    cli.add_output(ap, "bench", help="directory for sim.json (the figures)")
    cli.add_scenario(ap)
    ap.add_argument("--duration", type=float, default=30.0, metavar="S", help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, metavar="N", help="timed runs; the median is reported")
    ap.add_argument("--json", metavar="OUT", help="also write the figures as JSON here (default: only DIR/sim.json)")
    ap.add_argument("--study", action="store_true", help="instead: simulated seconds per wall second of a small "
                    "study on 1 and 2 local Dask workers, and their ratio (dualarm_sim.study.bench; DIR/study.json)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.study:
        from .study.bench import main as study_bench

        return study_bench(args)
    if not args.duration > 0.0:
        ap.error(f"--duration = {args.duration:g} s is out of range: allowed > 0 s")
    if args.repeat < 1:
        ap.error(f"--repeat = {args.repeat} is out of range: allowed >= 1")
    try:
        sc = load_scenario(args.scenario).with_overrides({"sim.duration": args.duration})
    except DualarmError as err:
        print(f"bench: {err}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    simulate(sc.with_overrides({"sim.duration": 0.01}))  # loads (or compiles) the kernels
    warmup = time.perf_counter() - t0
    walls = [simulate(sc).wall_time for _ in range(args.repeat)]
    wall = statistics.median(walls)
    steps = int(round(args.duration / sc.sim.dt))
    out = {"wall_time_s": wall, "us_per_step": wall / steps * 1e6,
           "real_time_factor": args.duration / wall, "runs_wall_time_s": walls,
           "scenario": sc.name, "duration_s": args.duration, "substeps": sc.sim.substeps,
           "arms": sc.k, "compiled": jit.ENABLED, "backend": jit.REASON, "warmup_s": warmup}
    print(f"scenario {sc.name}: {args.duration:g} s simulated, {steps} control steps, "
          f"RK4 substeps {sc.sim.substeps}, median of {len(walls)} runs")
    print(f"  plant kernels    {'compiled, ' if jit.ENABLED else 'Python: '}{jit.REASON}; "
          f"warm-up {warmup:.2f} s")
    print(f"  wall time        {wall:8.3f} s")
    print(f"  per control step {out['us_per_step']:8.1f} us (controller + plant)")
    print(f"  real-time factor {out['real_time_factor']:8.1f} x")
    text = json.dumps(out, indent=2) + "\n"
    for path in [args.output / "sim.json"] + ([Path(args.json)] if args.json else []):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    print(cli.wrote("bench", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
