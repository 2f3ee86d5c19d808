"""How a study scales with local workers: ``python -m dualarm_sim.bench --study``.

Runs the same small study (:data:`RUNS` runs of :data:`DURATION` s of the paper scenario,
the published gains, a payload drawn per run) on a local cluster of 1 and of 2 workers,
``repeat`` times in turn, and prints simulated seconds per wall second for each, their
medians and the ratio (target: 2 workers >= :data:`TARGET_RATIO` x one). The clock runs
from the first task submitted to the last row back: the cluster's start and each
worker's loading of the kernels (:func:`~dualarm_sim.experiments.study.engine.probe`) stay outside.
This prints figures; no test asserts on speed.
"""

from __future__ import annotations

import json
import statistics
import time

from dualarm_sim import cli
from dualarm_sim.experiments.study import engine
from dualarm_sim.experiments.study.results import simulated_seconds
from dualarm_sim.experiments.study.spec import spec_from_dict

#: The small study the bench times.
RUNS = 32
DURATION = 5.0
#: 2 workers against 1 on a 2-core machine.
TARGET_RATIO = 1.7


def small_spec(scenario: str = "paper"):
    """The bench's study: :data:`RUNS` runs of :data:`DURATION` s, the payload drawn."""
    return spec_from_dict({"scenario": scenario, "duration": DURATION, "samples": RUNS, "seed": 1,
                           "set": {"controller.model_object_mass": 2.0},
                           "vary": {"object.mass": {"uniform": [1.5, 3.0]}}}, name="bench")


def measure(spec, workers: int) -> dict:
    """Run every run of ``spec`` on ``workers`` local workers; simulated s per wall s."""
    todo = [(r, spec.overrides(r)) for r in range(spec.n_runs)]
    rows = []
    with engine.connect(None, workers) as client:
        batch = engine.batch_size(len(todo), workers)
        t0 = time.perf_counter()
        engine.execute(client, spec.base, todo, batch, rows.extend)
        wall = time.perf_counter() - t0
    sim = sum(simulated_seconds(r, spec.duration) for r in rows)
    return {"workers": workers, "runs": len(rows), "wall_s": wall, "simulated_s": sim,
            "sim_s_per_wall_s": sim / wall, "errors": sum(r["status"] == "error" for r in rows)}


def main(args) -> int:
    """The ``--study`` mode of :mod:`dualarm_sim.bench` (its parsed ``args``)."""
    spec = small_spec(args.scenario)
    trials = {1: [], 2: []}
    for _ in range(args.repeat):
        for w in trials:  # interleaved: the machine's load falls on both alike
            trials[w].append(measure(spec, w))
    med = {w: statistics.median(t["sim_s_per_wall_s"] for t in ts) for w, ts in trials.items()}
    ratio = med[2] / med[1]
    print(f"study bench: {spec.n_runs} runs of {DURATION:g} s ({args.scenario}), local Dask workers, "
          f"median of {args.repeat} interleaved trials")
    for w, ts in trials.items():
        each = ", ".join(f"{t['sim_s_per_wall_s']:.1f}" for t in ts)
        print(f"  {w} worker{'s' if w > 1 else ' '}  {med[w]:7.1f} simulated s per wall s  ({each})")
    print(f"  ratio      {ratio:7.2f} x  (target >= {TARGET_RATIO:g} x)")
    out = {"runs": spec.n_runs, "duration_s": DURATION, "scenario": args.scenario, "median_sim_s_per_wall_s":
           {str(w): m for w, m in med.items()}, "ratio": ratio, "target_ratio": TARGET_RATIO,
           "trials": {str(w): ts for w, ts in trials.items()}}
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "study.json").write_text(json.dumps(out, indent=2) + "\n")
    print(cli.wrote("bench", args.output))
    return 0
