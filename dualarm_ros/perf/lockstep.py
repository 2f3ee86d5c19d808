"""The sim clock measured: ``python -m dualarm_ros.bench --lockstep [--duration 10] [--repeat 3]``.

Runs ``run_all --clock sim`` (the lockstep graph, paper scenario) as a user does and times
the whole process from outside, start-up and teardown included, for each variant in turn
(``--variant``, comma-separated; runs interleaved, ``A B A B ...``, so a drift of the
machine's speed hits every variant alike):

- ``processes``: run_all's default, one process per node;
- ``compose``: ``run_all --compose``, the three nodes in one process;
- either with ``+record`` (``run_all --record DIR``, the recorder on every topic).

Per run, from the outside and from the plant's timing file (``run_all --timing``):

- ``wall_s``: launch of run_all to its exit;
- ``startup_s``: launch to the first command the plant accepted (``first_command_wall_ns``);
  ``offered_s``: launch to the moment the plant offered state 0 (every observer matched);
- ``run_s``: first command to the last step; ``steps_per_s`` over it;
- ``teardown_s``: the last step to run_all's exit (stopping the children, the summary,
  the bag's close);
- ``max_error_m`` (``--check``): max |x - x_offline| of the object position over every
  step, against ``dualarm_sim.simulation.simulator`` of the same scenario (the lockstep must be exact);
- ``lost`` (with the recorder): per topic, messages sent (the publishers' counts) minus
  messages recorded, less those sent before the recorder matched (only ``/clock`` at t = 0
  can be).

Medians over the runs are printed per variant, with the ratio of each variant's median
wall time to the first variant's.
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
import time
from pathlib import Path

import numpy as np

from dualarm_sim import cli
from dualarm_sim import json_text


def _bag_stats(bag: Path) -> tuple[dict, dict]:
    from dualarm_sim.recordings.reader import bag_metadata

    meta = bag_metadata(bag)
    counts = {t["topic_metadata"]["name"]: int(t["message_count"]) for t in meta["topics_with_message_count"]}
    stats = json.loads(meta["custom_data"]["dualarm.recorder_stats"])
    return counts, stats


def loss(work: Path, k: int) -> dict:
    """Per topic: sent (the publishers' own counts), recorded, early (before the recorder
    matched: DDS numbered them), lost = sent - early - recorded."""
    plant = dict(np.load(work / "timing" / "plant.npz"))
    ctrl = dict(np.load(work / "timing" / "controller.npz"))
    n = int(plant["sent"][0])
    sent = {"/joint_states": n, "/object/state": n, "/joint_commands": int(ctrl["commands_sent"][0]),
            "/controller/state": int(ctrl["states_sent"][0])}
    sent.update({f"/arm{i + 1}/wrench": n for i in range(k)})
    if "clock_sent" in plant:
        sent["/clock"] = int(plant["clock_sent"][0])
    counts, stats = _bag_stats(work / "bag")
    out = {}
    for topic, s in sent.items():
        rec = counts.get(topic, 0)
        first = (stats.get(topic) or {}).get("first_seq") or 1
        early = max(0, int(first) - 1)
        out[topic] = {"sent": s, "recorded": rec, "early": early, "lost": s - early - rec,
                      "seq_gaps": (stats.get(topic) or {}).get("seq_gaps")}
    return out


#: What a variant can add to ``run_all --clock sim``: the recorder, ``--affinity`` (plant and
#: controller on the last CPU, the rest on the others), Fast DDS's asynchronous publication
#: (``RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS``: a DDS thread sends, not the caller),
#: ``noviz``: without the viz node (``run_all --no-viz``).
OPTIONS = ("record", "affinity", "async", "noviz")


class Killed(RuntimeError):
    """run_all got SIGKILL from outside (a shared machine): the run is repeated, not counted."""


def _run_all_text(tree: Path | None) -> str:
    """run_all's source (of ``tree``, default this checkout), for the options it knows."""
    root = Path(__file__).resolve().parents[2] if tree is None else Path(tree)
    path = root / "dualarm_ros" / "run_all.py"
    return path.read_text() if path.exists() else ""


def run_once(variant: str, duration: float, env: dict, sets=(), check=None, keep: Path | None = None,
             extra=(), tree: Path | None = None) -> dict:
    """One ``run_all --clock sim`` run of ``variant`` (of the checkout ``tree``, default this one); its figures."""
    from dualarm_sim.params.scenario import load_scenario

    base, *opts = variant.split("+")
    if base not in ("processes", "compose") or any(o not in OPTIONS for o in opts):
        raise SystemExit(f"bench --lockstep: variant {variant!r} is not allowed: processes or compose, "
                         f"optionally followed by any of {', '.join('+' + o for o in OPTIONS)}")
    sc = load_scenario("paper")
    work = Path(tempfile.mkdtemp(prefix="dualarm_lockstep_")) if keep is None else keep
    work.mkdir(parents=True, exist_ok=True)
    for sub in ("bag", "out", "timing"):
        shutil.rmtree(work / sub, ignore_errors=True)
    cmd = [sys.executable, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", f"{duration:g}",
           "--output", str(work / "out"), "--timing", str(work / "timing")]
    if base == "compose":
        cmd.append("--compose")
    elif "--no-compose" in _run_all_text(tree):  # composed by default on the sim clock
        cmd.append("--no-compose")
    if "record" in opts:
        cmd += ["--record", str(work / "bag")]
    if "affinity" in opts:
        cmd.append("--affinity")
    if "noviz" in opts:
        cmd.append("--no-viz")
    if "async" in opts:
        env = dict(env, RMW_FASTRTPS_PUBLICATION_MODE="ASYNCHRONOUS")
    for assignment in sets:
        cmd += ["--set", assignment]
    cmd += list(extra)
    try:
        t0 = time.time_ns()
        m0 = time.monotonic()
        if tree is not None:  # another checkout of the project (A/B across commits)
            env = dict(env, PYTHONPATH=str(tree))
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=duration * 10 + 120,
                              cwd=tree)
        wall = time.monotonic() - m0
        t_exit = t0 + int(wall * 1e9)
        if proc.returncode == -9:
            raise Killed(f"run_all was killed (SIGKILL) from outside after {wall:.1f} s")
        if proc.returncode != 0:
            raise RuntimeError(f"run_all exited with {proc.returncode}:\n{proc.stdout[-1500:]}\n{proc.stderr[-2500:]}")
        plant = dict(np.load(work / "timing" / "plant.npz"))
        first = int(plant["first_command_wall_ns"][0])
        fin = int(plant["finished_wall_ns"][0])
        steps = int(plant["steps"][0])
        run_s = (fin - first) / 1e9
        fig = {"variant": variant, "wall_s": wall, "startup_s": (first - t0) / 1e9,
               "offered_s": (int(plant["offered_wall_ns"][0]) - t0) / 1e9,
               "run_s": run_s, "teardown_s": (t_exit - fin) / 1e9, "steps": steps,
               "steps_per_s": steps / run_s if steps >= MIN_RATED_STEPS and run_s > 0 else None}
        if check is not None:
            run = np.load(work / "out" / "run.npz")
            ticks = run["x_all_ticks"]
            n = check.x.shape[0]
            fig["all_steps_seen"] = bool(np.array_equal(ticks[:n], np.arange(n)))
            fig["max_error_m"] = float(np.abs(run["x_all"][:n] - check.x).max()) if fig["all_steps_seen"] else math.nan
        if "record" in opts:
            per = loss(work, sc.k)
            fig["lost"] = int(sum(max(0, v["lost"]) for v in per.values()))
            fig["seq_gaps"] = int(sum(v["seq_gaps"] or 0 for v in per.values()))
            fig["per_topic"] = per
        summary = json.loads((work / "out" / "summary.json").read_text())
        fig["cpu_percent"] = cpu = summary.get("cpu_percent", {})
        # CPU per step (µs) of each child, from its share over the run (run_all measures it
        # from the first state on, so start-up is left out and the run's end is in)
        span = fig["run_s"] + fig["teardown_s"]
        fig["cpu_us_per_step"] = ({n: pct / 100 * span / max(steps, 1) * 1e6 for n, pct in cpu.items()}
                                  if fig["run_s"] >= MIN_CPU_WINDOW_S else {})
        return fig
    finally:
        if keep is None:
            shutil.rmtree(work, ignore_errors=True)


KEYS = ("wall_s", "startup_s", "offered_s", "run_s", "teardown_s", "steps_per_s")

#: The fewest steps a rate (steps/s) is given for: over fewer, it is the first step's latency.
MIN_RATED_STEPS = 100
#: The shortest run a CPU share per step is given for (s): /proc counts CPU time in clock
#: ticks, and 1 % of one core needs 100 of them.
MIN_CPU_WINDOW_S = 100.0 / os.sysconf("SC_CLK_TCK")


def absent_reasons(runs: list[dict], checked: bool) -> list[str]:
    """Why a figure of the medians table is ``-`` (a short run, no --check), one phrase each."""
    out = []
    if any(r["steps_per_s"] is None for r in runs):
        fewest = min(r["steps"] for r in runs)
        out.append(f"steps/s absent: {fewest} step{'s' if fewest != 1 else ''} in a run, fewer than the "
                   f"{MIN_RATED_STEPS} a rate needs")
    if any(not r["cpu_us_per_step"] for r in runs):
        shortest = min(r["run_s"] for r in runs)
        out.append(f"CPU us/step absent: a run of {shortest:.3f} s, shorter than the {MIN_CPU_WINDOW_S:g} s "
                   f"(100 clock ticks) a CPU share needs")
    if not checked:
        out.append("max err m absent: --check not given (no offline run to compare with)")
    elif any(r.get("max_error_m") is None or not math.isfinite(r["max_error_m"]) for r in runs):
        out.append("max err m absent: the run's record lacks a step (every step must be seen to compare)")
    return out


def _median(values):
    """The median, or None when a value is absent (None)."""
    return None if any(v is None for v in values) else float(np.median(values))


def _cell(v, fmt: str) -> str:
    """A table cell: the figure, or ``-`` when absent (None or NaN), right-aligned as ``fmt``."""
    width = int("".join(ch for ch in fmt.split(".")[0] if ch.isdigit()) or 0)
    return f"{'-':>{width}s}" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def other_graphs() -> list[int]:
    """PIDs of project processes (``dualarm_ros``) that are not this bench or its children."""
    mine = {os.getpid()}
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ")
            ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if b"dualarm_ros" in cmd and int(d) not in mine and ppid not in mine:
            out.append(int(d))
    return out


def wait_idle(limit_s: float, quiet_s: float = 2.0) -> float:
    """On a shared machine: wait until no other project process has run for ``quiet_s``
    (another graph's SCHED_FIFO loops take the CPUs from a lockstep run), at most ``limit_s``.
    Returns the seconds waited."""
    t0 = time.monotonic()
    quiet_since = None
    while time.monotonic() - t0 < limit_s:
        if other_graphs():
            quiet_since = None
        elif quiet_since is None:
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since >= quiet_s:
            break
        time.sleep(0.2)
    return time.monotonic() - t0


def medians(runs: list[dict]) -> dict:
    out = {k: _median([r[k] for r in runs]) for k in KEYS}
    out["n"] = len(runs)
    names = sorted({n for r in runs for n in r.get("cpu_us_per_step", {})})
    out["cpu_us_per_step"] = {n: float(np.median([r["cpu_us_per_step"][n] for r in runs if n in r["cpu_us_per_step"]]))
                              for n in names}
    for k in ("max_error_m", "lost", "seq_gaps"):
        vals = [r[k] for r in runs if k in r]
        if vals:
            out[f"{k}_worst"] = max(vals)
    return out


#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-bench --lockstep",
    "dualarm-bench --lockstep --duration 10 --repeat 3 --check",
    "dualarm-bench --lockstep --variant processes --keep -o /tmp/lockstep",
]


@cli.command
def main(argv=None) -> int:
    ap = cli.parser("dualarm-bench --lockstep",
                    "Measure the sim clock's wall time: run_all --clock sim (the lockstep graph, paper "
                    "scenario) timed from outside, start-up and teardown included.", EXAMPLES)
    cli.add_output(ap, "bench", help="directory for lockstep.json (every run's figures and the medians) and, "
                   "with --keep, each run's outputs")
    cli.add_duration(ap, 10.0, "simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, metavar="N", help="runs per variant, interleaved")
    ap.add_argument("--variant", default="processes+record,processes",
                    help="comma-separated: processes or compose, optionally +record")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a parameter of the graph (run_all --set; repeatable; default: none)")
    ap.add_argument("--check", action="store_true",
                    help="compare every step's object position with dualarm_sim.simulation.simulator (the offline simulation)")
    ap.add_argument("--tree", type=Path, action="append", default=[], metavar="DIR",
                    help="run the graph of this checkout of the project (repeatable: each variant runs in each "
                         "tree in turn, labelled variant@DIR's name), to compare commits (default: this one)")
    ap.add_argument("--wait-idle", type=float, default=0.0, metavar="S",
                    help="before each run, wait (at most S s) until no other project process has run for 2 s "
                         "(a shared machine: other graphs take the CPUs); the wait is reported per run (default: 0, no wait)")
    ap.add_argument("--keep", nargs="?", const=True, default=False, metavar="DIR",
                    help="keep each run's outputs in OUTPUT/<variant>-<i> (--keep DIR, the old form, is "
                         "-o DIR --keep)")
    args = ap.parse_args(argv)
    if args.wait_idle < 0.0:
        ap.error(f"--wait-idle = {args.wait_idle:g} s is out of range: allowed >= 0 s")
    if args.repeat < 1:
        ap.error(f"--repeat = {args.repeat} is out of range: allowed >= 1")
    if isinstance(args.keep, str):      # the old --keep DIR
        args.output, args.keep = Path(args.keep), True
    cli.output_dir(ap, args)

    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # benchmarks never leave loopback
    env.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randrange(80, 101)))
    offline = None
    if args.check:
        from dualarm_sim.params.scenario import load_scenario
        from dualarm_sim.simulation.simulator import simulate

        offline = simulate(load_scenario("paper").with_overrides({"sim.duration": args.duration}))
    trees = args.tree or [None]
    labels = {}
    for v in args.variant.split(","):
        for t in trees:
            labels[v if t is None else f"{v}@{t.name}"] = (v, t)
    variants = list(labels)
    runs = {v: [] for v in variants}
    for i in range(args.repeat):
        for label in variants:
            v, tree = labels[label]
            keep = args.output / f"{label}-{i}" if args.keep else None
            for attempt in range(3):
                waited = wait_idle(args.wait_idle) if args.wait_idle else 0.0
                busy = bool(args.wait_idle and other_graphs())
                try:
                    r = run_once(v, args.duration, env, args.set, offline, keep, tree=tree)
                    r["waited_idle_s"], r["machine_busy_at_start"] = waited, busy
                    break
                except Killed as err:
                    print(f"lockstep {v}: {err}; run again", file=sys.stderr, flush=True)
            else:
                raise SystemExit("bench --lockstep: run_all killed from outside three times in a row")
            runs[label].append(r)
            v = label
            extra = ""
            if "max_error_m" in r:
                extra += f"  max|x - offline| {r['max_error_m']:.1e} m"
            if "lost" in r:
                extra += f"  lost {r['lost']}"
            if args.wait_idle:
                extra += f"  (waited {r['waited_idle_s']:.0f} s{', machine busy' if r['machine_busy_at_start'] else ''})"
            print(f"lockstep {v:18s} run {i + 1}: wall {r['wall_s']:6.2f} s  start-up {r['startup_s']:5.2f} s  "
                  f"run {r['run_s']:5.2f} s ({_cell(r['steps_per_s'], '6.0f')} steps/s)  teardown {r['teardown_s']:5.2f} s"
                  + extra, flush=True)
    med = {v: medians(rs) for v, rs in runs.items()}
    first = med[variants[0]]["wall_s"]
    print(f"lockstep, {args.duration:g} s simulated, medians of {args.repeat} (wall includes start-up and teardown):")
    print(f"  {'variant':20s}{'wall s':>9s}{'ratio':>7s}{'start-up s':>12s}{'offered s':>11s}{'run s':>8s}"
          f"{'steps/s':>9s}{'teardown s':>12s}{'max err m':>11s}{'lost':>6s}")
    for v in variants:
        m = med[v]
        print(f"  {v:20s}{m['wall_s']:9.2f}{m['wall_s'] / first:7.2f}{m['startup_s']:12.2f}{m['offered_s']:11.2f}"
              f"{m['run_s']:8.2f}{_cell(m['steps_per_s'], '9.0f')}{m['teardown_s']:12.2f}"
              f"{_cell(m.get('max_error_m_worst'), '11.1e')}{m.get('lost_worst', ''):>6}  CPU us/step: "
              + (", ".join(f"{n} {u:.0f}" for n, u in m["cpu_us_per_step"].items()) or "-"))
    for reason in absent_reasons([r for rs in runs.values() for r in rs], args.check):
        print(f"  - {reason}")
    text = json_text.dumps({"duration_s": args.duration, "set": args.set, "runs": runs, "medians": med},
                      indent=2, default=float) + "\n"
    (args.output / "lockstep.json").write_text(text)
    print(cli.wrote("bench --lockstep", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
