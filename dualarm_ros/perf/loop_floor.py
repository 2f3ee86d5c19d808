"""What this machine allows a 1 kHz Python loop: ``python -m dualarm_ros.perf.loop_floor``.

A plain loop with no ROS in it that sleeps until each 1 ms deadline, at the scheduling the
graph's loops get (SCHED_FIFO, one priority above ``run_all --rt``'s, falling back
silently where the OS refuses). It measures the same figures as ``dualarm_ros.bench``
measures for the controller's tick openings:

- period error |t_k+1 - t_k - dt| of its wake-ups: p50, p99, p99.9, max;
- the share of deadlines it kept. A wake-up later than the next deadline skips the
  deadlines that passed (as the graph's :class:`~dualarm_ros.runtime.loop.DeadlineLoop` does), so
  ``1 - kept`` is the share of ticks that even this loop loses;
- stalls: wake-ups at least 1 ms late (how many, their total and the longest).

``--spin`` wakes early and spins the rest, as the graph's loops do (``WAKE_EARLY_US``);
without it the loop only sleeps, costing almost no CPU, which makes it a *witness* that
can run beside the graph and see the machine stall (a virtual machine whose virtual CPU is
descheduled stalls every process on it). ``dualarm_ros.bench`` runs it both ways.
``--idle-poll`` holds run_all's PM QoS request (:mod:`dualarm_ros.runtime.pm_qos`) meanwhile.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

from dualarm_sim import cli
from dualarm_sim.analysis.metrics import distribution

from ..runtime.pm_qos import hold_idle_poll, release

#: The graph's loop threads run at run_all's RT_PRIORITY + 1 (common.boost_loop_thread).
PRIORITY = 41
STALL_NS = 1_000_000


class _Stop(Exception):
    pass


def _stop(_signum, _frame):
    raise _Stop


def run(duration: float, dt: float = 0.001, spin: bool = True, wake_early_us: int = 150,
        priority: int = PRIORITY) -> dict:
    """The loop itself; returns the figures (times in ms). SIGTERM ends it early, with the
    figures of the deadlines so far."""
    old_handler = signal.signal(signal.SIGTERM, _stop)
    try:
        old_sched = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        fifo = True
    except (OSError, AttributeError):
        fifo = False
    try:
        return _loop(duration, dt, spin, wake_early_us, fifo)
    finally:  # the caller's scheduling and SIGTERM handling come back
        if fifo:
            try:
                os.sched_setscheduler(0, old_sched[0], old_sched[1])
            except OSError:
                pass
        signal.signal(signal.SIGTERM, old_handler)


def _loop(duration: float, dt: float, spin: bool, wake_early_us: int, fifo: bool) -> dict:
    period = int(round(dt * 1e9))
    early = wake_early_us * 1000 if spin else 0
    n = int(round(duration / dt))
    wakes = []
    stalls = []
    now_ns = time.monotonic_ns
    t0 = now_ns() + 10 * period
    k = 0
    try:
        while k < n:
            due = t0 + k * period
            d = due - now_ns() - early
            if d > 0:
                time.sleep(d / 1e9)
            if spin:
                while now_ns() < due:
                    pass
            now = now_ns()
            wakes.append(now)
            late = now - due
            if late >= STALL_NS:
                stalls.append((time.time_ns(), late))
            k = max(k + 1, (now - t0) // period + 1)  # deadlines that passed meanwhile are lost
    except _Stop:
        n = max(1, k)
    import numpy as np

    w = np.asarray(wakes, dtype=np.int64)
    err = np.abs(np.diff(w) - period) / 1e6
    return {"duration_s": duration, "spin": spin, "sched_fifo": fifo, "deadlines": n,
            "kept_ratio": len(wakes) / n,
            "period_error_ms": distribution(err),
            **stall_figures(stalls, period, n),
            "stall_list": [[w, late] for w, late in stalls]}


def merge_stalls(*lists) -> list:
    """The union of several witnesses' (wall_ns at wake-up, late_ns) stalls, as the same
    pairs: overlapping stalls (two CPUs held at once) count once."""
    spans = sorted((t - late, t) for lst in lists for t, late in lst)
    merged = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(b, b - a) for a, b in merged]


def stall_figures(stalls, period_ns: int, nominal: int) -> dict:
    """Figures of (wall_ns, late_ns) stalls: count, total and longest (ms), and the share of
    ``nominal`` deadlines they cost (each stall of L loses L // period of them)."""
    lost = sum(late // period_ns for _, late in stalls)
    return {"stalls": len(stalls), "stalled_ms": float(sum(late for _, late in stalls) / 1e6),
            "longest_stall_ms": float(max(late for _, late in stalls) / 1e6) if stalls else 0.0,
            "deadlines_lost_to_stalls": int(lost),
            "stall_free_ratio": 1.0 - lost / nominal if nominal else float("nan")}


#: The shortest wall-clock run a tool of the 1 kHz loop measures (s), and why: its figures
#: are percentiles of the loop's periods, and a p99.9 needs 1000 of them.
MIN_DURATION_S = 1.0
MIN_DURATION_WHY = "a p99.9 of the 1 kHz loop's periods needs 1000 of them"


#: The examples at the end of ``--help``.
EXAMPLES = [
    'python -m dualarm_ros.perf.loop_floor --duration 20',
    'python -m dualarm_ros.perf.loop_floor --spin --cpu 1 --json',
]


@cli.command
def main(argv=None) -> int:
    ap = cli.parser("python -m dualarm_ros.perf.loop_floor", __doc__.split("\n")[0], EXAMPLES)
    cli.add_duration(ap, 20.0, "seconds", MIN_DURATION_S, MIN_DURATION_WHY)
    ap.add_argument("--spin", action="store_true", help="wake early and spin, as the graph's loops do")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    ap.add_argument("--priority", type=int, default=PRIORITY,
                    help="SCHED_FIFO priority, the graph's loop threads'")
    ap.add_argument("--cpu", type=int, help="pin to this CPU (a witness per CPU sees each one stall; default: not pinned)")
    ap.add_argument("--idle-poll", action="store_true",
                    help="hold the PM QoS request that keeps idle CPUs polling (dualarm_ros.runtime.pm_qos), as "
                         "run_all --idle-poll does")
    args = ap.parse_args(argv)
    held = hold_idle_poll() if args.idle_poll else None
    if args.cpu is not None:
        try:
            os.sched_setaffinity(0, {args.cpu})
        except (OSError, AttributeError):
            pass
    out = run(args.duration, spin=args.spin, priority=args.priority)
    out["idle_poll"] = held is not None
    release(held)
    if args.json:
        print(json.dumps(out), flush=True)
        return 0
    pe = out["period_error_ms"]
    print(f"plain 1 kHz loop, {args.duration:g} s, {'sleep + spin' if args.spin else 'sleep only'}, "
          f"SCHED_FIFO {'on' if out['sched_fifo'] else 'refused'}, idle CPUs "
          f"{'polling (PM QoS)' if out['idle_poll'] else 'sleeping as usual'}")
    print(f"  deadlines kept       {100 * out['kept_ratio']:.2f} %")
    print(f"  period error (ms)    p50 {pe['p50']:.3f}  p99 {pe['p99']:.3f}  p99.9 {pe['p999']:.3f}  max {pe['max']:.3f}")
    print(f"  stalls >= 1 ms       {out['stalls']}, {out['stalled_ms']:.1f} ms in all, longest "
          f"{out['longest_stall_ms']:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
