"""Speed of the offline simulation: ``python -m dualarm_sim.bench [-o DIR]``.

Runs the paper scenario (30 s by default) a few times and prints the median wall time,
microseconds per control step (controller plus plant) and the real-time factor. This is
a benchmark that prints figures; no test asserts on speed.

The plant's kernels are compiled with numba when it is installed (``dualarm_sim.jit``;
``--python`` runs everything in Python instead: ``simulate(..., compiled=False)``). A short warm-up run first loads them (or compiles
them, on the first run in a checkout); its wall time is reported as ``warmup_s``, apart
from the timed runs. The figures are written to ``DIR/sim.json`` (default: a new
``out/bench/<date>_<time>``).

Then each engine of ``plant.engine`` (:mod:`dualarm_sim.model.engines`) on its own: the plant's
cost per 1 ms of plant time (``step`` and ``measure`` of one control period, replaying the
controller's torques of a 1 s run, median of the runs), and the real-time factor of an
offline run of ``--duration`` on it through the plant interface's loop
(:mod:`dualarm_sim.simulation.plant_loop`, the controller in Python: what a MuJoCo run takes),
``engines`` in sim.json. Without MuJoCo its line names the extra to install.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from dualarm_sim import cli, jit
from dualarm_sim.control.controllers import FuzzySlidingModeController, make_controller
from dualarm_sim.simulation.simulator import simulate
from dualarm_sim import json_text


#: The examples at the end of ``--help``.
EXAMPLES = [
    "python -m dualarm_sim.bench                    # the offline loop (dualarm-bench: the graph's)",
    "python -m dualarm_sim.bench --duration 5 --repeat 1 --python   # loop, plant, controller in Python",
    "python -m dualarm_sim.bench --scenario three_arms -o /tmp/bench",
]


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m dualarm_sim.bench``."""
    ap = cli.scenario_parser("python -m dualarm_sim.bench",
                             "Time the offline simulation: wall time, microseconds per control step and the "
                             "real-time factor (median of a few runs, after a warm-up).", EXAMPLES,
                             ("bench", "directory for sim.json (the figures)"), (30.0, "simulated seconds per run"))
    ap.add_argument("--repeat", type=int, default=3, metavar="N", help="timed runs; the median is reported")
    ap.add_argument("--python", action="store_true",
                    help="time the Python loop with the plant and the controller in Python "
                         "(simulate(..., compiled=False)), not the compiled loop numba gives")
    ap.add_argument("--study", action="store_true", help="instead: simulated seconds per wall second of a small "
                    "study on 1 and 2 local Dask workers, and their ratio (dualarm_sim.experiments.study.bench; DIR/study.json)")
    return ap


@cli.command
def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.study:
        from dualarm_sim.experiments.study.bench import main as study_bench

        cli.output_dir(ap, args)
        return study_bench(args)
    if args.repeat < 1:
        ap.error(f"--repeat = {args.repeat} is out of range: allowed >= 1")
    sc = cli.chosen_scenario("bench", args, {"sim.duration": args.duration})
    if sc is None:
        return 2
    cli.output_dir(ap, args)
    compiled = False if args.python else None
    on = jit.ENABLED and not args.python
    backend = "turned off by --python" if args.python else jit.REASON
    t0 = time.perf_counter()
    simulate(sc.with_overrides({"sim.duration": 0.01}), compiled=compiled)  # loads (or compiles) the kernels
    warmup = time.perf_counter() - t0
    walls = [simulate(sc, compiled=compiled).wall_time for _ in range(args.repeat)]
    wall = statistics.median(walls)
    steps = int(round(args.duration / sc.sim.dt))
    out = {"wall_time_s": wall, "us_per_step": wall / steps * 1e6,
           "real_time_factor": args.duration / wall, "runs_wall_time_s": walls,
           "scenario": sc.name, "duration_s": args.duration, "substeps": sc.sim.substeps,
           "arms": sc.k, "compiled": on, "backend": backend, "warmup_s": warmup}
    print(f"scenario {sc.name}: {args.duration:g} s simulated, {steps} control steps, "
          f"RK4 substeps {sc.sim.substeps}, median of {len(walls)} runs")
    print(f"  plant kernels    {'compiled, ' if on else 'Python: '}{backend}; "
          f"warm-up {warmup:.2f} s")
    print(f"  wall time        {wall:8.3f} s")
    print(f"  per control step {out['us_per_step']:8.1f} us (controller + plant)")
    print(f"  real-time factor {out['real_time_factor']:8.1f} x")
    out.update(_loop_figures(sc, args.repeat, steps, args.duration, compiled))
    out["engines"] = engine_figures(sc, args.repeat)
    text = json_text.dumps(out, indent=2) + "\n"
    (args.output / "sim.json").write_text(text)
    print(cli.wrote("bench", args.output))
    return 0


def _loop_figures(sc, repeat: int, steps: int, duration: float, compiled: bool | None = None) -> dict:
    """Whole simulate() calls (set-up and result included) through the default path and the
    generic loop, and the controller's update per call; printed and returned for sim.json."""
    def whole(**kw):
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            simulate(sc, compiled=compiled, **kw)
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    fast = whole()
    generic = whole(controller=make_controller(sc, compiled))
    fig = {"whole_call_us_per_step": fast / steps * 1e6, "whole_call_real_time_factor": duration / fast,
           "generic_loop_us_per_step": generic / steps * 1e6, "generic_loop_real_time_factor": duration / generic}
    print(f"  whole call       {fig['whole_call_us_per_step']:8.1f} us per step, "
          f"{fig['whole_call_real_time_factor']:.1f} x (set-up and result included)")
    print(f"  generic loop     {fig['generic_loop_us_per_step']:8.1f} us per step, "
          f"{fig['generic_loop_real_time_factor']:.1f} x (Python loop calling the controller object; "
          f"the default path is {generic / fast:.1f} x faster)")
    if sc.method == "baseline":
        return fig
    fig["update_us"] = us = _update_us(sc, repeat)
    print("  controller update, Python form " + ", ".join(f"{k.replace('_', ' ')} {v:.2f}" for k, v in us.items())
          + " us per call")
    return fig


def engine_figures(sc, repeat: int) -> dict:
    """Per engine: the plant's microseconds per 1 ms of plant time, and the real-time factor of
    an offline run of ``sc.sim.duration`` through the plant loop (once: a MuJoCo run is long)."""
    from dualarm_sim.model.engines import engine_error, make_plant
    from dualarm_sim.simulation.plant_loop import simulate_plant

    dt = sc.sim.dt
    taus = simulate(sc.with_overrides({"sim.duration": min(1.0, sc.sim.duration)})).tau.tolist()
    print("  engine       plant per 1 ms of plant time   offline run on the plant loop (controller in Python)")
    figs = {}
    for engine in ("analytic", "mujoco"):
        on = sc.with_overrides({"plant.engine": engine})
        missing = engine_error(on)
        if missing:
            figs[engine] = {"unavailable": missing}
            print(f"  {engine:12s} {missing}")
            continue
        runs = []
        for _ in range(max(repeat, 3)):
            plant = make_plant(on)
            t0 = time.perf_counter()
            for tau in taus:
                plant.step(tau, dt)
                plant.measure()
            runs.append((time.perf_counter() - t0) / len(taus) * (1e-3 / dt) * 1e6)
        wall = simulate_plant(on).wall_time
        figs[engine] = {"plant_us_per_ms": statistics.median(runs), "loop_wall_time_s": wall,
                        "loop_real_time_factor": sc.sim.duration / wall}
        if engine == "mujoco":
            figs[engine].update(integrator=on.plant.integrator, timestep_s=on.plant.timestep)
        print(f"  {engine:12s} {figs[engine]['plant_us_per_ms']:8.1f} us{'':21s}"
              f"{wall:.2f} s for {sc.sim.duration:g} s: {figs[engine]['loop_real_time_factor']:.2f} x real time")
    return figs


def _update_us(sc, repeat: int) -> dict:
    """Median microseconds per FuzzySlidingModeController.update over the inputs of a 1 s generic
    run: Python form (the ROS node's, graph.compiled_kernels false), with the model's terms
    compiled (compiled_kernels true) and with the step itself compiled."""
    short = sc.with_overrides({"sim.duration": min(1.0, sc.sim.duration)})
    calls = []
    ctrl = make_controller(short)

    class _Recording:
        out, state, reset = ctrl.out, ctrl.state, ctrl.reset

        @staticmethod
        def update(*a):
            calls.append(a)
            return ctrl.update(*a)

    simulate(short, controller=_Recording())
    forms = {"python": make_controller(short, compiled=False), "compiled_terms": make_controller(short, compiled=True)}
    if jit.ENABLED:
        forms["compiled_step"] = FuzzySlidingModeController.from_scenario(short, True, compiled_step=True)
    figs = {}
    for name, c in forms.items():
        runs = []
        for _ in range(max(repeat, 5)):
            c.reset()
            u = c.update
            t0 = time.perf_counter()
            for a in calls:
                u(*a)
            runs.append((time.perf_counter() - t0) / len(calls) * 1e6)
        figs[name] = statistics.median(runs)
    return figs


if __name__ == "__main__":
    sys.exit(main())
