"""The recorder's CPU while it records the default graph: ``python -m benchmarks.recorder_cpu``.

``python -m benchmarks.recorder_cpu [--runs 3] [--window 10] [--warm-up 3] [--keep DIR]
[-- run_all options]``

Each run starts ``run_all --clock wall --record BAG`` (the defaults: paper scenario, two arms,
1 kHz), waits ``--warm-up`` s after the recorder's bag has its first chunk, then reads the
recorder's ``utime + stime`` (``/proc/<pid>/stat``, the whole process) over ``--window`` s,
and per thread: the receive loop (main thread), ``bag-writer`` and Fast DDS's ``dds.*``
threads. Prints each run's percent of one core, the bag's message rate and DDS sequence
gaps, the datagrams the kernel dropped on the recorder's UDP sockets, the graph's health
(plant safe holds, late ticks), and the median over the runs; ``--json OUT`` writes them.

The figure means something only for a healthy graph: on a machine that cannot hold the
graph at 1 kHz (another graph beside it, a loaded host) the recorder receives less and
costs less. Each run says when another graph ran beside it; before each run the tool
waits (``--quiet-wait``) until none does.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dualarm_sim.cli import command, seconds_at_least
from dualarm_sim.recordings.reader import bag_metadata

from dualarm_ros.runtime.process import cpu_ticks
from dualarm_sim import json_text

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
#: The shortest measuring window (s), and why: /proc counts CPU time in clock ticks.
MIN_WINDOW_S = 100 * TICK_S
MIN_WINDOW_WHY = f"CPU time counts in {TICK_S * 1e3:g} ms ticks: 1 % of one core needs 100 of them"


def _child(parent: int, pattern: str, timeout: float) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kids = subprocess.run(["pgrep", "-P", str(parent), "-f", pattern], capture_output=True,
                              text=True).stdout.split()
        if kids:
            return int(kids[0])
        time.sleep(0.1)
    raise RuntimeError(f"no child of {parent} matching {pattern!r} within {timeout} s")


def other_graphs() -> list[int]:
    """PIDs of graph nodes running now (another run_all on this machine shares the cores)."""
    out = subprocess.run(["pgrep", "-f", r"dualarm_ros\.(nodes\.|record|run_all|foxglove)"], capture_output=True,
                         text=True).stdout.split()
    pids = []
    for p in out:
        try:
            argv0 = Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")[0]
        except OSError:
            continue
        if b"python" in argv0 and int(p) != os.getpid():  # not a flock or timeout waiting to start one
            pids.append(int(p))
    return pids


def wait_quiet(timeout: float) -> bool:
    """Wait until no other graph runs (up to ``timeout`` s); False if one still does."""
    end = time.monotonic() + timeout
    while other_graphs():
        if time.monotonic() > end:
            return False
        time.sleep(1.0)
    return True


def thread_ticks(pid: int) -> dict[str, int]:
    """utime + stime per kind of thread of ``pid``: ``receive`` (the main thread),
    ``bag-writer``, ``dds`` (Fast DDS's threads, ``dds.*``) and ``other``."""
    out: dict[str, int] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            text = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        comm = text[text.index("(") + 1:text.rindex(")")]
        fields = text.rsplit(")", 1)[1].split()
        kind = ("receive" if tid == str(pid) else "bag-writer" if comm == "bag-writer"
                else "dds" if comm.startswith("dds.") else "other")
        out[kind] = out.get(kind, 0) + int(fields[11]) + int(fields[12])
    return out


def udp_drops(pid: int) -> int:
    """Datagrams the kernel dropped on ``pid``'s UDP sockets so far (receive buffer full):
    the ``drops`` column of ``/proc/net/udp`` for the socket inodes the process holds."""
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    except OSError:
        return 0
    drops = 0
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if len(f) > 12 and f[9] in inodes:
                drops += int(f[-1])
    return drops


def one_run(bag: Path, window: float, warm_up: float, extra: list[str], env: dict) -> dict:
    """One recorded run; the recorder's CPU over ``window`` s after ``warm_up`` s."""
    duration = warm_up + window + 10.0  # start-up takes a few wall seconds of it
    cmd = [sys.executable, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", str(duration),
           "--record", str(bag), "--output", str(bag.parent / "run"), *extra]
    log = open(bag.parent / "run_all.log", "w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    try:
        rec = _child(proc.pid, "dualarm_ros.record", 30.0)
        mcap = bag / f"{bag.name}_0.mcap"
        end = time.monotonic() + 30.0
        while not (mcap.exists() and mcap.stat().st_size > 50_000) and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(warm_up)
        ours = {proc.pid, *(int(p) for p in subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                                                             text=True).stdout.split())}
        c0, k0, t0 = cpu_ticks(rec), thread_ticks(rec), time.monotonic()
        beside = False
        while time.monotonic() < t0 + window:
            time.sleep(min(1.0, max(0.0, t0 + window - time.monotonic())))
            beside = beside or bool(set(other_graphs()) - ours)
        c1, k1, t1 = cpu_ticks(rec), thread_ticks(rec), time.monotonic()
        drops = udp_drops(rec)
        if c0 is None or c1 is None:
            raise RuntimeError(f"the recorder (pid {rec}) ended before the measurement did")
        proc.wait(timeout=duration + 120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    out = (bag.parent / "run_all.log").read_text()
    md = bag_metadata(bag)
    stats = json.loads(md["custom_data"]["dualarm.recorder_stats"])
    gaps = sum(s["seq_gaps"] for s in stats.values() if s["publishers"] <= 1)
    seconds = md["duration"]["nanoseconds"] / 1e9
    holds = re.search(r"^\s+safe_holds\s+(\d+)", out, re.M)
    late = re.search(r"tick_late_ms_p99 ([0-9.]+)", out)
    threads = {k: round(100.0 * (k1.get(k, 0) - k0.get(k, 0)) * TICK_S / (t1 - t0), 1) for k in k1}
    return {"recorder_cpu_percent": 100.0 * (c1 - c0) * TICK_S / (t1 - t0), "threads_percent": threads,
            "messages": md["message_count"], "topics": len(md["topics_with_message_count"]),
            "msg_per_s": md["message_count"] / max(seconds, 1e-9), "seq_gaps": gaps,
            "returncode": proc.returncode, "other_graph_during": beside, "udp_drops": drops,
            "graph_safe_holds": int(holds.group(1)) if holds else None,
            "plant_tick_late_ms_p99": float(late.group(1)) if late else None,
            "gaps_per_topic": {t: s["seq_gaps"] for t, s in stats.items() if s["seq_gaps"]}, "recorder_line": next(
                (ln for ln in out.splitlines() if "record: " in ln and "messages on" in ln), "")}


@command
def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    from dualarm_sim.cli import parser

    ap = parser("python -m benchmarks.recorder_cpu", __doc__.split("\n")[0],
                ["python -m benchmarks.recorder_cpu --runs 3",
                 "python -m benchmarks.recorder_cpu --runs 1 --keep out/recorder_cpu -- --no-viz"])
    ap.add_argument("--runs", type=int, default=3, help="graph runs; the median is printed")
    ap.add_argument("--window", type=seconds_at_least(MIN_WINDOW_S, MIN_WINDOW_WHY), default=10.0, metavar="S",
                    help=f"seconds of CPU measured per run; at least {MIN_WINDOW_S:g} s: {MIN_WINDOW_WHY}".replace("%", "%%"))
    ap.add_argument("--warm-up", type=seconds_at_least(0.0, "a wait"), default=3.0, metavar="S",
                    help="seconds after the bag appears before measuring")
    ap.add_argument("--keep", type=Path, metavar="DIR", help="keep each run's bag in DIR/run<i>; DIR must be new or "
                    "empty unless --overwrite")
    ap.add_argument("--overwrite", action="store_true", help="keep the bags in DIR although it holds files")
    ap.add_argument("--quiet-wait", type=float, default=300.0,
                    help="before each run, wait up to S s until no other graph runs on the machine")
    ap.add_argument("--json", type=Path, help="write the figures to this file")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs = {args.runs} is out of range: allowed >= 1")
    if args.keep is not None:  # the one output policy: a DIR given must be new or empty
        from dualarm_sim.cli import OutputError, claim

        try:
            claim(args.keep, args.overwrite)
        except OutputError as err:
            ap.error(str(err).replace("--output", "--keep", 1))
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    runs = []
    for i in range(args.runs):
        quiet = wait_quiet(args.quiet_wait)
        load = os.getloadavg()[0]
        with tempfile.TemporaryDirectory(prefix="recorder_cpu_") as tmp:
            base = (args.keep / f"run{i}") if args.keep else Path(tmp)
            base.mkdir(parents=True, exist_ok=True)
            r = one_run(base / "bag", args.window, args.warm_up, extra, env)
        r.update(other_graph_before=not quiet, load_average_1min=load)
        r["healthy"] = (quiet and not r["other_graph_during"] and r["graph_safe_holds"] == 0 and r["seq_gaps"] == 0
                        and r["returncode"] == 0)
        runs.append(r)
        print(f"run {i + 1}: recorder {r['recorder_cpu_percent']:.1f} % of one core, {r['msg_per_s']:.0f} msg/s on "
              f"{r['topics']} topics, sequence gaps {r['seq_gaps']}, run_all exit {r['returncode']}, "
              f"UDP datagrams dropped {r['udp_drops']}, graph: safe holds {r['graph_safe_holds']}, plant late p99 {r['plant_tick_late_ms_p99']} ms, "
              f"threads {', '.join(f'{k} {v:.1f}' for k, v in sorted(r['threads_percent'].items()))}, "
              f"load {load:.1f}{'' if quiet and not r['other_graph_during'] else ', ANOTHER GRAPH RAN BESIDE IT'}",
              flush=True)
    med = statistics.median(r["recorder_cpu_percent"] for r in runs)
    print(f"recorder CPU, median of {len(runs)}: {med:.1f} % of one core "
          f"({', '.join('%.1f' % r['recorder_cpu_percent'] for r in runs)})")
    healthy = [r["recorder_cpu_percent"] for r in runs if r["healthy"]]
    med_healthy = statistics.median(healthy) if healthy else None
    print(f"healthy runs (no safe hold, no sequence gap, no other graph beside): {len(healthy)} of {len(runs)}"
          + (f", median {med_healthy:.1f} % of one core" if healthy else ""))
    if args.json:
        args.json.write_text(json_text.dumps({"median_recorder_cpu_percent": med, "median_healthy": med_healthy,
                                         "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
