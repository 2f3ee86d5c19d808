"""The 1 kHz loop measured: ``dualarm-bench [--duration 20] [-o DIR]`` (``python -m dualarm_ros.bench``).

Writes the figures to ``DIR/graph.json`` (default: a new ``out/bench/<date>_<time>``) and,
with ``--keep``, each run's bag, outputs and timing to ``DIR/<variant>``.

Runs the whole graph on the wall clock with the recorder on (``run_all --record``), on
the paper scenario, then the naive baseline (:mod:`dualarm_ros.perf.naive_baseline`: a
tutorial-style two-process rclpy pair with the same message types, rate and topology),
in the same invocation, and prints both side by side with their ratios.

Measured for the graph (from the nodes' per-tick timing files, ``run_all --timing``,
and the bag; :mod:`.graph_figures`):

- ``tick_ratio``: plant ticks in [0, duration) that got a command (from the bag) /
  nominal ticks (duration / dt);
- ``period_error_ms``: |t_k+1 - t_k - dt| of the controller's tick openings, p50, p99,
  p99.9, max;
- ``latency_ms``: state -> command, measured by the plant: receipt of a command minus
  the wall time at which the state it answers (named by its stamp) was published;
- ``state_age_ms`` and ``reference_age_ms``: at each computed tick, now minus the
  state's stamp, and now minus the receipt of the newest reference window (with the
  reference's lead ahead of the state);
- ``lost_messages``: per topic, messages the publisher reports sending minus messages
  in the bag (and commands sent minus commands the plant received), summed;
- ``mse`` [x1, x2] of the run, and ``cpu_percent`` per process (percent of one core);
- ``watchdog_engagements``, ``late_command_ticks`` and ``hold_ticks``: how often the
  plant's watchdog engaged, and the periods that ran on a late (older, held) command or in
  the safe hold (the plant's timing file);
- ``internal_force_error_rms_N`` over every tick and over the ticks commanded in time
  (:func:`dualarm_ros.launch.monitor.command_timing`): a late command spikes the internal
  force, so the first holds its target only when nothing is late.

The unit tests assert what holds on a loaded machine (tracking, the internal force on
ticks commanded in time, fault handling); what only holds on a quiet one (every tick
commanded, no watchdog engagement, rate, latency) is measured here, against ``TARGETS``.

Variants (``--variant``, comma-separated): ``compose`` (plant, controller and reference as
nodes of one process handing their streams over in-process, run_all's default),
``processes`` (one process per node, ``run_all --no-compose``), each optionally with
``+rt`` (SCHED_FIFO for the 1 kHz processes) and ``+affinity`` (CPU pinning); ``both``
(the default) is ``compose+rt,processes+rt``. The headline figures are the first
variant's. ``--repeat N`` runs each N times, interleaved, and the CPU budget table
(:data:`CPU_BUDGET`) gives the median per process.
Speed targets live here, never in unit tests.
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from dualarm_sim import cli

from ..runtime.process import die_with_parent
from .graph_figures import WITNESS_EXTRA_S, attribute_late_ticks, graph_figures, witness_figures
from dualarm_sim import json_text

#: What the graph should achieve on this project's test machine, idle (printed, never asserted).
TARGETS = {"tick_ratio": 0.999, "period_p99_ms": 0.2, "latency_p99_ms": 1.0, "lost": 0, "mse": 1e-8,
           "watchdog_engagements": 0, "late_command_ticks": 0, "internal_force_rms_N": 0.1}

#: The CPU budget of the default graph at 1 kHz with the recorder and viz (% of one core,
#: from /proc, median over the runs): half of a 2-core machine in all.
CPU_BUDGET = {"loop": 60.0, "viz": 5.0, "record": 20.0, "run_all": 5.0, "total": 100.0}

#: The processes that make up the loop: the composed graph, or its three nodes.
LOOP_PROCESSES = ("graph", "plant", "controller", "reference")


def cpu_budget_rows(cpu: dict) -> dict:
    """A run's CPU per budget line: the loop's processes summed, each observer, the total."""
    rows = {"loop": sum(v for k, v in cpu.items() if k in LOOP_PROCESSES)}
    for name in ("viz", "record", "run_all"):
        rows[name] = cpu.get(name, 0.0)
    rows["total"] = sum(cpu.values())
    return rows


def targets_line() -> str:
    """The targets, in words, from :data:`TARGETS`."""
    t = TARGETS
    return (f"ticks >= {100 * t['tick_ratio']:g} %, period p99 <= {t['period_p99_ms']:g} ms, latency p99 <= "
            f"{t['latency_p99_ms']:g} ms, {t['lost']} lost, MSE <= {t['mse']:g}, {t['watchdog_engagements']} watchdog "
            f"engagements, {t['late_command_ticks']} late commands, internal-force error RMS <= "
            f"{t['internal_force_rms_N']:g} N")


def completed_verdict(summary_file: Path, duration: float) -> str | None:
    """run_all's verdict line of a run whose plant reached its end; None when it did not
    (or wrote no summary). A run that collapsed is measured, not an error of the bench:
    its holds and late ticks are figures of the table."""
    try:
        s = json.loads(summary_file.read_text())
    except (OSError, ValueError):
        return None
    reached = s.get("plant_time_reached_s") or 0.0
    return s.get("verdict_line") if reached + 1e-6 >= duration - 0.01 else None


def run_graph(duration: float, variant: str, env: dict, keep: Path | None = None, witness: bool = False,
              sets=()) -> dict:
    """One run_all run of ``variant``: ``compose`` or ``processes``, plus ``+rt`` / ``+affinity``."""
    from dualarm_sim.params.scenario import load_scenario

    sc = load_scenario("paper")
    work = Path(tempfile.mkdtemp(prefix="dualarm_bench_")) if keep is None else keep
    work.mkdir(parents=True, exist_ok=True)
    for sub in ("bag", "out", "timing"):
        shutil.rmtree(work / sub, ignore_errors=True)
    cmd = [sys.executable, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", str(duration),
           "--record", str(work / "bag"), "--output", str(work / "out"), "--timing", str(work / "timing")]
    base, *levers = variant.split("+")
    if base not in ("compose", "processes") or any(lv not in ("rt", "affinity", "noviz") for lv in levers):
        raise SystemExit(f"bench: variant {variant!r} is not allowed: compose or processes, optionally "
                         "followed by +rt, +affinity and/or +noviz (run_all --no-viz)")
    cmd.append("--compose" if base == "compose" else "--no-compose")
    cmd += [{"noviz": "--no-viz"}.get(lv, f"--{lv}") for lv in levers]
    if "rt" not in levers:
        cmd.append("--no-rt")
    for assignment in sets:
        cmd += ["--set", assignment]
    try:
        # With --witness: one per CPU, above the graph's priorities, so only the machine can
        # hold them up (a virtual CPU the host deschedules). Each costs ~1 % of a core, but
        # preempting the loops 2000 times a second shows in the graph's latency tail.
        witnesses = [subprocess.Popen([sys.executable, "-m", "dualarm_ros.perf.loop_floor", "--json", "--priority", "90",
                                       "--cpu", str(cpu), "--duration", str(duration + WITNESS_EXTRA_S)], env=env,
                                      stdout=subprocess.PIPE, text=True, preexec_fn=die_with_parent)
                     for cpu in (sorted(os.sched_getaffinity(0)) if witness else [])]
        try:
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=duration + 120)
        finally:
            seen = []
            for w in witnesses:
                w.terminate()
                seen.append(w.communicate(timeout=30)[0])
        verdict = completed_verdict(work / "out" / "summary.json", duration)
        if proc.returncode != 0 and verdict is None:
            raise RuntimeError(f"run_all exited with {proc.returncode}:\n{proc.stderr[-2000:]}")
        if proc.returncode != 0:  # a run to its end that run_all judged ERROR (a hold, lost tracking): figures
            print(f"bench: {verdict}", flush=True)
        fig = graph_figures(work, sc.k, sc.sim.dt, duration)
        fig["verdict"] = verdict
        epoch_ns = fig.pop("_epoch_ns")
        fig["machine_stalls"] = witness_figures(seen, epoch_ns, sc.sim.dt, duration)
        plant_late = np.load(work / "timing" / "plant.npz")["tick_late_ns"]
        fig["plant_late_ticks"] = attribute_late_ticks(plant_late, seen, epoch_ns, sc.sim.dt)
        return fig
    finally:
        if keep is None:
            shutil.rmtree(work, ignore_errors=True)


def floor(duration: float, env: dict) -> dict:
    """The plain loop alone (loop_floor --spin): what this machine allows right now."""
    out = subprocess.run([sys.executable, "-m", "dualarm_ros.perf.loop_floor", "--json", "--spin", "--duration",
                          str(duration)], env=env, capture_output=True, text=True, timeout=duration + 60)
    f = json.loads(out.stdout.strip().splitlines()[-1])
    f.pop("stall_list", None)
    return {"tick_ratio": f["kept_ratio"], "period_error_ms": f["period_error_ms"], "lost_messages": 0,
            "latency_ms": {}, "cpu_percent": {}, "machine_stalls": {k: f[k] for k in (
                "stalls", "stalled_ms", "longest_stall_ms", "deadlines_lost_to_stalls", "stall_free_ratio")}}


def ratios(project: dict, baseline: dict) -> dict:
    """baseline / project for errors and latency (> 1: we are better), project / baseline for ticks."""
    def div(a, b):
        return a / b if b and not math.isnan(b) and not math.isnan(a) else math.nan

    return {"tick_ratio": div(project["tick_ratio"], baseline["tick_ratio"]),
            "period_p99": div(baseline["period_error_ms"]["p99"], project["period_error_ms"]["p99"]),
            "period_max": div(baseline["period_error_ms"]["max"], project["period_error_ms"]["max"]),
            "latency_p99": div(baseline["latency_ms"]["p99"], project["latency_ms"]["p99"])}


def _row(name, *cells) -> str:
    return f"  {name:34s}" + "".join(f"{c:>18s}" for c in cells)


def _f(v, fmt="{:.3f}") -> str:
    if isinstance(v, (int, np.integer)):
        return str(v)
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def print_table(res: dict) -> None:
    cols = [name for name in res["variants"]] + (["naive baseline"] if res.get("baseline") else []) + (
        ["plain loop alone"] if res.get("floor") else [])
    runs = [res["variants"][n] for n in res["variants"]] + ([res["baseline"]] if res.get("baseline") else []) + (
        [res["floor"]] if res.get("floor") else [])
    print(f"dualarm_ros.bench: {res['duration_s']:g} s, wall clock, recorder on; targets: {targets_line()}; idle "
          f"CPUs {'polling (PM QoS)' if res.get('idle_poll') else 'sleeping as usual'}")
    print(_row("", *cols))
    print(_row("ticks achieved / nominal", *[_f(100 * r["tick_ratio"], "{:.2f} %") for r in runs]))

    def stalls(r, fmt):
        m = r.get("machine_stalls") or {}
        return fmt(m) if m.get("stalls") is not None else "n/a"

    print(_row("machine stalls >= 1 ms: n, ms", *[stalls(r, lambda m: f"{m['stalls']}, {m['stalled_ms']:.0f}")
                                                   for r in runs]))
    print(_row("  longest (ms), ticks they cost", *[
        stalls(r, lambda m: f"{m['longest_stall_ms']:.1f}, {100 * (1 - m['stall_free_ratio']):.2f} %")
        for r in runs]))
    for q in ("p50", "p99", "p999", "max"):
        print(_row(f"tick-period error {q} (ms)", *[_f(r["period_error_ms"].get(q)) for r in runs]))
    for q in ("p50", "p99", "max"):
        print(_row(f"state->command latency {q} (ms)", *[_f(r["latency_ms"].get(q)) for r in runs]))
    print(_row("state age at tick p50/max (ms)", *[
        (_f(r["state_age_ms"]["p50"]) + "/" + _f(r["state_age_ms"]["max"], "{:.1f}")) if "state_age_ms" in r
        else "n/a" for r in runs]))
    print(_row("reference age p50 (ms), lead min", *[
        (_f(r["reference_age_ms"]["p50"], "{:.1f}") + ", " + _f(r["reference_lead_ms_min"], "{:.0f}"))
        if "reference_age_ms" in r else "n/a" for r in runs]))
    def plate(r, fmt):
        p = r.get("plant_late_ticks")
        return fmt(p) if p else "n/a"

    print(_row("plant ticks > 1 ms late (in stalls)", *[
        plate(r, lambda p: f"{p['late_over_1ms']} ({p['during_machine_stalls'] if p['witness'] else '-'})")
        for r in runs]))
    print(_row("  plant late max, outside stalls", *[
        plate(r, lambda p: f"{p['max_ms']:.1f}, " + (f"{p['max_outside_stalls_ms']:.1f}" if p["witness"] else "-"))
        for r in runs]))
    print(_row("commands late (previous one held)", *[str(r.get("commands_late", "n/a")) for r in runs]))
    print(_row("periods in the safe hold", *[str(r.get("hold_ticks", "n/a")) for r in runs]))
    print(_row("lost messages", *[str(r["lost_messages"]) for r in runs]))
    print(_row("MSE x1", *[_f(r["mse"][0], "{:.2e}") if "mse" in r else "n/a" for r in runs]))
    print(_row("MSE x2", *[_f(r["mse"][1], "{:.2e}") if "mse" in r else "n/a" for r in runs]))
    print(_row("internal-force error RMS (N)", *[_f(r.get("internal_force_error_rms_N"), "{:.4f}") for r in runs]))
    print(_row("  commanded in time, late (N)", *[
        _f(r["internal_force_error_in_time_rms_N"], "{:.4f}") + ", " + _f(r["internal_force_error_late_rms_N"], "{:.3f}")
        if "internal_force_error_in_time_rms_N" in r else "n/a" for r in runs]))
    print(_row("watchdog engagements", *[str(r.get("watchdog_engagements", "n/a")) for r in runs]))
    names = sorted({k for r in runs for k in r["cpu_percent"]})
    for i, name in enumerate(names):
        print(_row("CPU, % of one core" if i == 0 else "", *[
            f"{name} {r['cpu_percent'][name]:.0f}" if name in r["cpu_percent"] else "" for r in runs]))
    from .absent import absent_lines, ratio_text

    for line in absent_lines(res):  # why a graph's cell is n/a
        print(line)
    print_cpu_budget(res)
    if res.get("ratios"):
        print("  ratios against the naive baseline (> 1: better than the baseline):")
        for k, v in res["ratios"].items():
            print(f"    {k:14s} {ratio_text(k, v)}")
    sys.stdout.flush()


def cpu_median(runs: list) -> dict:
    """Per budget line (:func:`cpu_budget_rows`), the median over the runs (% of one core)."""
    rows = [cpu_budget_rows(c) for c in runs]
    return {k: float(np.median([r[k] for r in rows])) for k in CPU_BUDGET} if rows else {}


def print_cpu_budget(res: dict) -> None:
    """The CPU budget table: each variant's median per line against :data:`CPU_BUDGET`, with
    the naive baseline's processes beside it."""
    med = res.get("cpu_median") or {}
    if not med:
        return
    n = max(len(v) for v in res.get("cpu_runs", {}).values())
    base = (res.get("baseline") or {}).get("cpu_percent", {})
    print(f"  CPU budget, % of one core (median of {n} run{'s' if n != 1 else ''}; target in brackets):")
    print(_row("", *med, *(["naive baseline"] if base else [])))
    for line, target in CPU_BUDGET.items():
        what = {"loop": "plant + controller + reference", "viz": "viz", "record": "recorder",
                "run_all": "run_all's monitor", "total": "all of the run"}[line]
        cells = [f"{m[line]:.1f}{'' if m[line] <= target else ' OVER'}" for m in med.values()]
        if base:
            cells.append(f"{sum(base.values()):.1f}" if line in ("loop", "total") else "-")
        print(_row(f"{what} [<= {target:g}]", *cells))


#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-bench --duration 20 --repeat 3",
    "dualarm-bench --variant processes+rt --no-baseline -o /tmp/bench --keep",
    "dualarm-bench --lockstep --duration 10 --repeat 3",
]


@cli.command
def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--lockstep" in argv:  # the sim clock's wall time: dualarm_ros.perf.lockstep
        from .lockstep import main as lockstep_main

        argv.remove("--lockstep")
        return lockstep_main(argv)
    ap = cli.parser("dualarm-bench",
                    "Measure the graph's 1 kHz loop on the wall clock, beside a plain loop and a naive "
                    "rclpy baseline. --lockstep [options]: the sim clock's wall time instead "
                    "(python -m dualarm_ros.bench --lockstep --help).", EXAMPLES)
    cli.add_output(ap, "bench", help="directory for graph.json (the figures) and, with --keep, each run's files")
    from .loop_floor import MIN_DURATION_S, MIN_DURATION_WHY

    cli.add_duration(ap, 20.0, "seconds of wall-clock run per variant", MIN_DURATION_S, MIN_DURATION_WHY)
    ap.add_argument("--variant", default="both", help="comma-separated variants: compose, processes (each "
                    "optionally +rt, +affinity, +noviz: SCHED_FIFO, CPU pinning, no viz node), or both (= compose+rt,processes+rt, "
                    "run_all's default and its --no-compose)")
    ap.add_argument("--repeat", type=int, default=1, metavar="N",
                    help="run each variant N times, interleaved; the CPU budget table gives the medians")
    ap.add_argument("--no-baseline", action="store_true", help="skip the naive baseline")
    ap.add_argument("--no-floor", action="store_true", help="skip the plain loop alone (dualarm_ros.perf.loop_floor)")
    ap.add_argument("--witness", action="store_true", help="run a stall witness per CPU beside the graph and "
                    "attribute the plant's late ticks; it perturbs the graph (latency p99 0.83-0.84 ms without, "
                    "1.09-1.21 ms with, in two pairs), so it is off by default")
    ap.add_argument("--keep", nargs="?", const=True, default=False, metavar="DIR",
                    help="keep each run's bag, outputs and timing in OUTPUT/<variant> (--keep DIR, the old "
                         "form, is -o DIR --keep)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter of the graph (run_all --set; repeatable), to measure a lever, "
                         "e.g. graph.catch_up_wait=0 (default: none)")
    ap.add_argument("--idle-poll", action="store_true",
                    help="hold the PM QoS request that keeps idle CPUs polling (run_all --idle-poll, "
                         "dualarm_ros.runtime.pm_qos) for the whole invocation, so the graph, the plain loop and the "
                         "baseline all run under it")
    args = ap.parse_args(argv)
    if not 1 <= args.repeat <= 100:
        ap.error(f"--repeat = {args.repeat} is out of range: allowed 1 to 100")
    if isinstance(args.keep, str):      # the old --keep DIR
        args.output, args.keep = Path(args.keep), True
    cli.output_dir(ap, args)
    from ..runtime.pm_qos import hold_idle_poll

    # Held by the bench for all its runs (run_all need not ask again); released when it exits.
    held = hold_idle_poll() if args.idle_poll else None

    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # benchmarks never leave loopback
    env.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randrange(80, 101)))  # 0-101: no port clashes
    variants = ["compose+rt", "processes+rt"] if args.variant == "both" else args.variant.split(",")
    res = {"duration_s": args.duration, "variants": {}, "set": args.set, "idle_poll": held is not None,
           "cpu_runs": {v: [] for v in variants}}
    for i in range(args.repeat):  # interleaved, so a busy spell of the machine spreads over the variants
        for v in variants:
            print(f"bench: graph ({v}) for {args.duration:g} s, run {i + 1} of {args.repeat} ...", flush=True)
            keep = args.output / (v if args.repeat == 1 else f"{v}-{i + 1}") if args.keep else None
            fig = run_graph(args.duration, v, env, keep, witness=args.witness, sets=args.set)
            res["cpu_runs"][v].append(fig["cpu_percent"])
            res["variants"].setdefault(v, fig)  # the first run's figures; CPU as the median below
    res["cpu_median"] = {v: cpu_median(runs) for v, runs in res["cpu_runs"].items()}
    if not args.no_floor:
        print(f"bench: a plain 1 kHz loop alone for {args.duration:g} s (the machine's floor) ...", flush=True)
        res["floor"] = floor(args.duration, env)
    if not args.no_baseline:
        from .naive_baseline import run_baseline

        print(f"bench: naive baseline for {args.duration:g} s ...", flush=True)
        res["baseline"] = run_baseline(args.duration, env)
    head = res["variants"][variants[0]]
    out = {key: head[key] for key in ("tick_ratio", "period_error_ms", "latency_ms", "lost_messages", "mse",
                                      "cpu_percent")}
    out["variant"] = variants[0]
    out["idle_poll"] = res["idle_poll"]
    if res.get("baseline"):
        b = res["baseline"]
        out["baseline"] = {key: b[key] for key in ("tick_ratio", "period_error_ms", "latency_ms", "lost_messages",
                                                   "cpu_percent") if key in b}
        res["ratios"] = out["ratios"] = ratios(head, b)
    out["variants"] = res["variants"]
    out["cpu_runs"], out["cpu_median"], out["cpu_budget"] = res["cpu_runs"], res["cpu_median"], CPU_BUDGET
    out["machine_stalls"] = head.get("machine_stalls")
    if res.get("floor"):
        out["floor"] = res["floor"]
    print_table(res)
    (args.output / "graph.json").write_text(json_text.dumps(out, indent=2) + "\n")
    print(cli.wrote("bench", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
