"""Why the plant's ticks were late: ``python -m benchmarks.late_ticks [--duration 30]`` (as root).

Runs the graph on the wall clock (``run_all --timing``) under the kernel's tracer (ftrace,
``/sys/kernel/tracing``: scheduler switches and wake-ups, timer starts and expiries, on
the monotonic trace clock), then explains each *episode* of late plant ticks: a tick that
started more than ``--threshold`` (1 ms) after its deadline, with the catch-up ticks
that follow it. The tick of the episode that lost the most time (it started the longest
after its deadline, or after the previous tick when catching up) is traced back, over
that time and the period before it, to one of:

``timer late``
    A timer the plant slept on expired more than ``SLACK_S`` (0.5 ms) after its expiry
    time: the CPU did not take the interrupt in time. With the CPU idle, this is a
    virtual CPU the host did not run (or a deep idle state); ``run_all --idle-poll``
    addresses the latter.
``waited for its CPU``
    Woken (or preempted) in time, it ran more than ``SLACK_S`` later: another task held
    its CPU. The task is named. Under a kernel without preemption a lower-priority task
    inside a long system call holds even a SCHED_FIFO loop. If the CPU was idle, the CPU
    itself did not run (a virtual CPU the host had taken away).
``CPU stalled while running``
    It was on its CPU, but that CPU recorded no event at all (not even the scheduler
    tick) for more than ``SLACK_S``: the host took the virtual CPU away, or interrupts
    were off.
``blocked on another thread``
    It slept with no timer across its deadline until another thread woke it (named): a
    lock or a queue it shares with that thread, e.g. a DDS thread of its own process.
``own work``
    None of these: the plant's own computation made it late.

This needs root (or tracefs access) and changes the tracer's settings for the run;
it restores them afterwards. Nothing else is changed. Other options are passed to
run_all after ``--``, e.g. ``-- --idle-poll``.
"""

from __future__ import annotations

import argparse
import bisect
import collections
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dualarm_sim import cli

from .ftrace import Tracer, threads_of, wait_for_plant
from dualarm_sim import json_text

#: Lateness of a timer, a wake-up or a silent CPU that counts as a cause (s).
SLACK_S = 0.5e-3
#: Late ticks this close (in ticks) belong to one episode.
EPISODE_GAP = 3

_HEAD = re.compile(r"^\s*(.+?)-(\d+)\s+\[(\d+)\]\s+\S+\s+(\d+\.\d+):\s+(\w+):\s(.*)$")
_SWITCH = re.compile(r"prev_comm=(.*?) prev_pid=(\d+) prev_prio=(\d+) prev_state=(\S+) ==> "
                     r"next_comm=(.*?) next_pid=(\d+) next_prio=(\d+)")
_WAKEUP = re.compile(r"comm=(.*?) pid=(\d+) prio=(\d+) target_cpu=(\d+)")
_TSTART = re.compile(r"hrtimer=(\S+) function=(\S+) expires=(\d+)")
_TEXPIRE = re.compile(r"hrtimer=(\S+) function=(\S+) now=(\d+)")


class PlantLog:
    """The events that concern one thread, from an ftrace text stream.

    ``events``: (t_s, kind, cpu, info) in time order, kind one of ``in`` (switched in;
    info = the task it replaced), ``out`` (switched out; info = its state), ``wake``
    (cpu = the target CPU; info = (the task then on it, (comm, pid) of the waker)),
    ``timer`` (one of its sleep timers expired; info = (lateness_s, the task then on that
    CPU)); a task is (comm, pid, prio). ``cpu_events``: per CPU, the times of all its
    events (to find silent stretches).
    """

    def __init__(self, tid: int):
        self.tid = str(tid)
        self.events: list[tuple] = []
        self.cpu_events: dict[int, list[float]] = collections.defaultdict(list)
        self._timers: dict[str, int] = {}
        self._current: dict[int, tuple[str, str, str]] = {}

    def feed(self, line: str) -> None:
        m = _HEAD.match(line)
        if m is None:
            return
        comm, pid, cpu, ts, event, rest = m[1], m[2], int(m[3]), float(m[4]), m[5], m[6]
        self.cpu_events[cpu].append(ts)
        if event == "sched_switch":
            s = _SWITCH.search(rest)
            if s is None:
                return
            self._current[cpu] = (s[5], s[6], s[7])
            if s[2] == self.tid:
                self.events.append((ts, "out", cpu, s[4]))
            if s[6] == self.tid:
                self.events.append((ts, "in", cpu, (s[1], s[2], s[3])))
        elif event == "sched_wakeup":
            s = _WAKEUP.search(rest)
            if s is not None and s[2] == self.tid:
                target = int(s[4])
                self.events.append((ts, "wake", target, (self._current.get(target), (comm, pid))))
        elif event == "hrtimer_start":
            if pid == self.tid:
                s = _TSTART.search(rest)
                if s is not None and s[2].startswith("hrtimer_wakeup"):
                    self._timers[s[1]] = int(s[3])
        elif event == "hrtimer_expire_entry":
            s = _TEXPIRE.search(rest)
            if s is not None and s[1] in self._timers:
                late = (int(s[3]) - self._timers.pop(s[1])) / 1e9
                self.events.append((ts, "timer", cpu, (late, self._current.get(cpu))))

    def times(self) -> list[float]:
        return [e[0] for e in self.events]


def episodes(tick_late_ns, threshold_ns: int = 1_000_000) -> list[list[int]]:
    """Runs of late ticks (index = tick k): late by more than ``threshold_ns``, at most
    ``EPISODE_GAP`` ticks apart."""
    late = np.asarray(tick_late_ns)
    out: list[list[int]] = []
    for k in np.nonzero(late > threshold_ns)[0]:
        if out and k - out[-1][-1] <= EPISODE_GAP:
            out[-1].append(int(k))
        else:
            out.append([int(k)])
    return out


def _task(t) -> str:
    return f"{t[0]} (pid {t[1]}, prio {t[2]})" if t else "?"


def explain(log: PlantLog, due_s: float, start_s: float, period_s: float = 1e-3) -> dict:
    """The cause of one late tick due at ``due_s`` that started at ``start_s`` (both on
    the trace clock), from the thread's events in [due - period, start]: of the causes
    found (module docstring), the one that cost the most; the others under ``also``."""
    times = log.times()
    a = bisect.bisect_left(times, due_s - period_s)
    b = bisect.bisect_right(times, start_s)
    window = log.events[a:b]
    recent = log.events[max(0, a - 50):b]
    found = []
    late_timers = [e for e in window if e[1] == "timer" and e[3][0] > SLACK_S]
    if late_timers:
        worst = max(late_timers, key=lambda e: e[3][0])
        held = worst[3][1]
        found.append({"cause": "timer late", "by_ms": worst[3][0] * 1e3, "cpu": worst[2],
                      "cpu_was": "idle" if held is not None and held[1] == "0" else _task(held)})
    # Woken or preempted, then switched in late.
    pending = None   # the wake-up (or preemption) the thread has not yet run after
    running = False
    worst = None
    for e in recent:
        if e[1] == "out":
            running = False
            pending = e if str(e[3]).startswith("R") else None  # preempted: still wants its CPU
        elif e[1] == "wake" and not running and pending is None:
            pending = e
        elif e[1] == "in":
            running = True
            if pending is not None:
                wait = e[0] - pending[0]
                if e[0] >= due_s - period_s and (worst is None or wait > worst[0]):
                    worst = (wait, pending, e)
            pending = None
    if worst is not None and worst[0] > SLACK_S:
        wait, woke, ran = worst
        holder = woke[3][0] if woke[1] == "wake" else ran[3]
        # An idle CPU never keeps a runnable task waiting: that CPU itself did not run.
        found.append({"cause": "waited for its CPU", "by_ms": wait * 1e3, "cpu": ran[2],
                      "held_by": "idle: the CPU itself did not run" if holder and holder[1] == "0"
                      else _task(holder)})
    # Asleep with no timer across its deadline, until another thread woke it: blocked on
    # that thread (a lock or a queue it shares with it).
    timer_wakes = [e[0] for e in window if e[1] == "timer"]
    asleep = None
    for e in recent:
        if e[1] == "out":
            asleep = e if not str(e[3]).startswith("R") else None
        elif e[1] == "wake" and asleep is not None:
            by_timer = any(abs(e[0] - t) < 5e-6 for t in timer_wakes)
            cost = e[0] - max(asleep[0], due_s)
            if not by_timer and e[0] > due_s - period_s and e[0] - asleep[0] > SLACK_S and cost > SLACK_S / 2:
                found.append({"cause": "blocked on another thread", "by_ms": cost * 1e3, "cpu": e[2],
                              "woken_by": f"{e[3][1][0]} (pid {e[3][1][1]})"})
            asleep = None
    # On its CPU, with that CPU silent.
    gap, gap_cpu = 0.0, None
    on = None
    for e in recent + [(start_s, "end", None, None)]:
        if e[1] == "in":
            on = (e[0], e[2])
        elif e[1] in ("out", "end") and on is not None:
            g = _silence(log.cpu_events[on[1]], max(on[0], due_s - period_s), min(e[0], start_s))
            if g > gap:
                gap, gap_cpu = g, on[1]
            on = None
    if gap > SLACK_S:
        found.append({"cause": "CPU stalled while running", "by_ms": gap * 1e3, "cpu": gap_cpu})
    if not found:
        return {"cause": "own work", "by_ms": (start_s - due_s) * 1e3}
    found.sort(key=lambda c: -c["by_ms"])
    top = dict(found[0])
    if len(found) > 1:
        top["also"] = [f"{c['cause']} {c['by_ms']:.2f} ms" for c in found[1:]]
    return top


def _silence(cpu_times: list[float], t0: float, t1: float) -> float:
    """The longest stretch in [t0, t1] with no event on a CPU (its event times sorted)."""
    if t1 <= t0:
        return 0.0
    i = bisect.bisect_left(cpu_times, t0)
    j = bisect.bisect_right(cpu_times, t1)
    edges = [t0] + cpu_times[i:j] + [t1]
    return max(b - a for a, b in zip(edges, edges[1:]))


def analyse(trace_lines, tid: int, tick_late_ns, epoch_ns: int, realtime_minus_mono_ns: int,
            dt: float = 1e-3, threshold_ns: int = 1_000_000) -> dict:
    """Explain every episode of late ticks of thread ``tid``; ``tick_late_ns[k]`` is how
    late tick k (due at ``epoch_ns + k dt`` on the realtime clock) started."""
    log = PlantLog(tid)
    for line in trace_lines:
        log.feed(line)
    late = np.asarray(tick_late_ns, dtype=np.int64)
    period_ns = int(round(dt * 1e9))
    rows = []
    def deadline(k):
        return (epoch_ns + k * period_ns - realtime_minus_mono_ns) / 1e9

    def start(k):
        return deadline(k) + late[k] / 1e9

    for ep in episodes(late, threshold_ns):
        # The tick where the episode lost the most: a tick may start at its deadline, or
        # right after the previous one when catching up; it started this much after that.
        def lost(k):
            return start(k) - max(deadline(k), start(k - 1) if k > 0 else -math.inf)

        k = max(ep, key=lost)
        why = explain(log, start(k) - lost(k), start(k), dt)
        rows.append({"tick": ep[0], "late_ticks": len(ep), "first_late_ms": late[ep[0]] / 1e6,
                     "max_late_ms": float(late[ep].max() / 1e6), "explained_tick": k,
                     "lost_ms": lost(k) * 1e3, **why})
    by_cause = collections.Counter(r["cause"] for r in rows)
    ticks_by_cause = collections.Counter()
    for r in rows:
        ticks_by_cause[r["cause"]] += r["late_ticks"]
        r["cpu_did_not_run"] = cpu_did_not_run(r)
    return {"ticks": int(late.size), "late_ticks": int((late > threshold_ns).sum()),
            "episodes": len(rows), "by_cause": dict(by_cause), "late_ticks_by_cause": dict(ticks_by_cause),
            "cpu_did_not_run": {"episodes": sum(r["cpu_did_not_run"] for r in rows),
                                "late_ticks": sum(r["late_ticks"] for r in rows if r["cpu_did_not_run"])},
            "rows": rows}


def cpu_did_not_run(row: dict) -> bool:
    """Whether an episode's cause is the plant's CPU not running at all: a timer late on an
    idle CPU, a wake-up an idle CPU did not switch to, or a CPU with no event while the
    plant was on it. Only the host (a virtual CPU it took away) or hardware explains those."""
    cause = row["cause"]
    return (cause == "CPU stalled while running"
            or (cause == "timer late" and row.get("cpu_was") == "idle")
            or (cause == "waited for its CPU" and row.get("held_by", "").startswith("idle")))


def name_owners(res: dict, owners: dict[str, str]) -> None:
    """Append the owning process to each task named in the rows ("pid 123" -> "pid 123, controller")."""
    def sub(m):
        owner = owners.get(m[1])
        return f"pid {m[1]}, {owner}" if owner else m[0]

    for r in res["rows"]:
        for key in ("held_by", "cpu_was", "woken_by"):
            if key in r:
                r[key] = re.sub(r"pid (\d+)", sub, r[key])


def _print(res: dict) -> None:
    print(f"late_ticks: {res['late_ticks']} of {res['ticks']} plant ticks started more than "
          f"{res['threshold_ms']:g} ms late, in {res['episodes']} episodes")
    for r in res["rows"]:
        where = r.get("held_by") or r.get("cpu_was") or r.get("woken_by") or ""
        print(f"  tick {r['tick']:6d}  {r['late_ticks']:3d} late, first {r['first_late_ms']:6.2f} ms, "
              f"max {r['max_late_ms']:6.2f} ms; tick {r['explained_tick']} lost {r['lost_ms']:.2f} ms "
              f"<- {r['cause']} ({r['by_ms']:.2f} ms"
              + (f", cpu {r['cpu']}" if r.get("cpu") is not None else "") + (f", {where}" if where else "") + ")"
              + (f"; also {', '.join(r['also'])}" if r.get("also") else ""))
    print("  episodes by cause: " + ", ".join(f"{k} {v}" for k, v in sorted(res["by_cause"].items())))
    print("  late ticks by cause: " + ", ".join(f"{k} {v}" for k, v in sorted(res["late_ticks_by_cause"].items())))
    gone = res["cpu_did_not_run"]
    print(f"  the plant's CPU did not run: {gone['episodes']} of {res['episodes']} episodes, "
          f"{gone['late_ticks']} of {res['late_ticks']} late ticks")


#: The examples at the end of ``--help``.
EXAMPLES = [
    'python -m benchmarks.late_ticks --duration 30',
    'python -m benchmarks.late_ticks --duration 10 --threshold 0.5 -o /tmp/late',
    'python -m benchmarks.late_ticks --json',
]


@cli.command
def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = cli.parser("python -m benchmarks.late_ticks", __doc__.split("\n")[0], EXAMPLES)
    cli.add_duration(ap, 30.0, "seconds of wall-clock run")
    ap.add_argument("--threshold", type=float, default=1.0, help="a tick this many ms late is late")
    ap.add_argument("-o", "--output", type=Path, metavar="DIR",
                    help="keep the trace (about 13 MB per second), the timing files and late_ticks.json here "
                         "(default: a temporary directory, trace deleted)")
    ap.add_argument("--out", dest="output", type=Path, help=argparse.SUPPRESS)   # deprecated alias
    ap.add_argument("--overwrite", action="store_true", help="write into DIR although it holds files")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args(argv)
    if args.threshold <= 0:
        ap.error(f"--threshold = {args.threshold} is not allowed: a lateness > 0 ms")
    if args.output is not None:  # the one output policy: a DIR given must be new or empty
        try:
            cli.claim(args.output, args.overwrite)
        except cli.OutputError as err:
            ap.error(str(err))
    out = args.output or Path(tempfile.mkdtemp(prefix="dualarm_late_ticks_"))
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"
    cmd = [sys.executable, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", str(args.duration),
           "--timing", str(out / "timing"), "--output", str(out / "run")] + extra
    tracer = Tracer()
    a, b, c = time.monotonic_ns(), time.time_ns(), time.monotonic_ns()
    offset = b - (a + c) // 2
    try:
        tracer.start()
        proc = subprocess.Popen(cmd, env=env)
        kids = wait_for_plant(proc)
        plant = kids.get("plant", kids.get("compose"))
        owners: dict[str, str] = {}
        while proc.poll() is None:  # which process each thread belongs to, to name them
            for name, pid in [("run_all", proc.pid)] + sorted(kids.items()):
                owners.update(threads_of(pid, name))
            time.sleep(1.0)
        code = proc.wait()
        tracer.stop(out / "trace.txt")
    finally:
        tracer.restore()
    if code != 0 or plant is None:
        print(f"late_ticks: run_all exited with {code}" + ("" if plant else "; no plant process found"),
              file=sys.stderr)
        return 1
    summary = json.loads((out / "run" / "summary.json").read_text())
    late = np.load(out / "timing" / "plant.npz")["tick_late_ns"]
    with open(out / "trace.txt") as f:
        res = analyse(f, plant, late, int(summary["epoch_ns"]), offset,
                      threshold_ns=int(args.threshold * 1e6))
    res["threshold_ms"] = args.threshold
    res["realtime_minus_mono_ns"] = offset
    name_owners(res, owners)
    res["run_all"] = cmd[2:]
    (out / "late_ticks.json").write_text(json_text.dumps(res, indent=2) + "\n")
    if args.output is None:
        (out / "trace.txt").unlink()  # hundreds of MB; kept only with --out
    if args.json:
        print(json.dumps(res))
    else:
        _print(res)
        print(f"  {'trace, ' if args.output else ''}timing and late_ticks.json in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
