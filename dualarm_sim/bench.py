"""Speed of the offline simulation: ``python -m dualarm_sim.bench [--json OUT]``.

Runs the paper scenario (30 s by default) a few times and prints the median wall time,
microseconds per control step (controller plus plant) and the real-time factor. This is
a benchmark that prints figures; no test asserts on speed.

The plant's kernels are compiled with numba when it is installed (``dualarm_sim.jit``;
``DUALARM_JIT=0`` turns that off). A short warm-up run first loads them (or compiles
them, on the first run in a checkout); its wall time is reported as ``warmup_s``, apart
from the timed runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from . import jit
from .params import load_scenario
from .simulate import simulate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dualarm_sim.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs; the median is reported (default 3)")
    ap.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario).with_overrides({"sim.duration": args.duration})
    t0 = time.perf_counter()
    simulate(sc.with_overrides({"sim.duration": 0.01}))  # loads (or compiles) the kernels
    warmup = time.perf_counter() - t0
    walls = [simulate(sc).wall_time for _ in range(max(1, args.repeat))]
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
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
            fh.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
