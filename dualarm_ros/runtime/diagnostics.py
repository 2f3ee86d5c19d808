"""What a node reports about itself: rejected-input counts and the /diagnostics message."""

from __future__ import annotations

import itertools
import math

class Counter(dict):
    """Per-reason counts of rejected input."""

    def add(self, reason: str) -> None:
        self[reason] = self.get(reason, 0) + 1

    @property
    def total(self) -> int:
        return sum(self.values())

    def arrays(self) -> dict:
        """The counts as a node's timing file holds them at exit (the 1 Hz report lags by up
        to a second): ``rejected_reasons`` and ``rejected_counts``, in the same order."""
        reasons = sorted(self)
        return {"rejected_reasons": reasons, "rejected_counts": [self[r] for r in reasons]}


def status_message(node, status, values: dict, rejected: Counter):
    """A DiagnosticArray of one DiagnosticStatus with ``values`` and the rejected-input
    counts per reason."""
    from diagnostic_msgs.msg import DiagnosticArray, KeyValue

    for reason, n in sorted(rejected.items()):
        values[f"rejected: {reason}"] = str(n)
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    from .rcl import refresh_sim_time

    msg = DiagnosticArray(status=[status])
    refresh_sim_time(node)  # the lean loop takes /clock only on demand
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def recent(samples, n: int = 1000) -> list:
    """The newest ``n`` entries of a deque, newest first: what the 1 Hz diagnostics summarise.

    (Sorting a whole run's samples each second stalled the 1 kHz loop for tens of ms.)
    """
    return list(itertools.islice(reversed(samples), n))


def sent_counts(pairs) -> dict:
    """``{"sent: <topic>": "<n>"}`` for (publisher, messages sent) pairs: what a recorder
    compares its per-topic counts with."""
    return {f"sent: {pub.topic_name}": str(n) for pub, n in pairs}


def finite(values) -> bool:
    for v in values:
        if not math.isfinite(v):
            return False
    return True



def loop_stats_steps(tick_wall, period_ns: int, **series):
    """A loop's rate and period error (ms) over the last window of tick times, and the
    p50/p99/max of each named series of ns durations (``compute=...`` gives
    ``compute_ms_p50`` ...), in steps: a generator that yields None while it sorts, then the
    dict (idle work, :mod:`dualarm_ros.runtime.idle`)."""
    from dualarm_sim.analysis.metrics import percentile

    w = recent(tick_wall)[::-1]
    per = sorted(abs((b - a) - period_ns) / 1e6 for a, b in zip(w, w[1:]))
    yield
    out = {}
    for name, values in series.items():
        v = sorted(x / 1e6 for x in recent(values))
        yield
        out.update({f"{name}_ms_p50": percentile(v, 0.5), f"{name}_ms_p99": percentile(v, 0.99),
                    f"{name}_ms_max": v[-1] if v else float("nan")})
    span = (w[-1] - w[0]) / 1e9 if len(w) > 1 else float("nan")
    out.update({"rate_hz": (len(w) - 1) / span if len(w) > 1 and span > 0 else float("nan"),
                "period_error_ms_p50": percentile(per, 0.5), "period_error_ms_p99": percentile(per, 0.99),
                "period_error_ms_max": per[-1] if per else float("nan")})
    yield out


class Reporter:
    """A node's ``/diagnostics``: once a second as idle work, and at once (:meth:`publish_now`)
    with a run's final counts.

    ``values_steps`` is a generator function that yields while it sorts (each step at most
    ~0.2 ms) and returns ``(level, message, values)``; the node's source gates
    (``node.source_gates``) and rejected-input counts (``node.rejected``) are added here.
    """

    def __init__(self, node, idle, name: str, values_steps):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock

        self.node, self.name, self.values_steps, self.idle = node, name, values_steps, idle
        self.pub = node.create_publisher(DiagnosticArray, "diagnostics", 10)
        node.create_timer(1.0, self.soon, clock=Clock())

    def soon(self) -> None:
        """Queue a report as idle work (the 1 Hz timer's, and a node's at a moment a launcher
        waits for, such as the plant's first step: on the sim clock a run can be seconds of
        plant time in before the first 1 Hz report)."""
        self.idle.add(self.steps, "diagnostics")

    def publish_now(self) -> None:
        for _ in self.steps():
            pass

    def steps(self):
        """The diagnostics in steps (a generator for :class:`~.idle.IdleWork`)."""
        from diagnostic_msgs.msg import DiagnosticStatus

        level, message, values = yield from self.values_steps()
        for gate in set(getattr(self.node, "source_gates", {}).values()):
            values.update(gate.diagnostics())
        yield
        st = DiagnosticStatus(name=self.name, hardware_id="dualarm_sim", level=level, message=message)
        msg = status_message(self.node, st, values, self.node.rejected)
        yield
        self.pub.publish(msg)
