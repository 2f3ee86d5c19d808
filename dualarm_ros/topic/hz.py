"""``hz TOPIC``: the rate at which a topic's messages arrive.

About once a second while messages arrive, two lines as the Jazzy ``ros2 topic hz``
prints them::

    average rate: 20.003
    \tmin: 0.049s max: 0.051s std dev: 0.00042s window: 41

computed over the last ``--window`` intervals.  The subscription is raw (messages are not
deserialised) and best effort, so it matches any publisher; on a busy machine the tool
itself may not keep up with a kHz topic and miss messages.  With one publisher on the
topic, the intervals are therefore taken from the publisher's send times and sequence
numbers (the DDS message info), so a missed message neither slows the rate nor widens an
interval, and a third line says how many were missed::

    \tlost: 12 of 1000 messages in the window (1.2 %), by the publisher's sequence numbers

With several publishers (whose numbers interleave) or no sequence numbers, the receive
times (``time.monotonic_ns``) are used, as ros2 topic hz does.  ``--count N`` exits after
N reports; ``--timeout S`` gives up after S seconds, with status 1 if the ``--count``
reports were not all printed by then.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque

from .api import Session, ToolError, positive_int, positive_seconds
from ..runtime.lifeline import POLL_S, STOP

HELP = "Print the rate at which a topic's messages arrive"

#: The examples at the end of ``--help``.
EXAMPLES = [
    'dualarm-topic hz /joint_states',
    'dualarm-topic hz /controller/state --window 1000 --count 3',
]

#: Intervals the statistics cover unless ``--window`` says otherwise (as in Jazzy).
DEFAULT_WINDOW_SIZE = 10000
#: Queue depth of the raw subscription: deep enough to ride out a scheduling hiccup.
QUEUE_DEPTH = 100
#: A report is due once the latest message is this much newer than the last reported (ns).
REPORT_PERIOD_NS = 1_000_000_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topic_name", metavar="TOPIC",
                        help="the topic to measure, e.g. /joint_states")
    parser.add_argument("--window", "-w", dest="window_size", metavar="N", type=positive_int,
                        default=DEFAULT_WINDOW_SIZE,
                        help="compute the statistics over the last N intervals "
                             "(default: %(default)s)")
    parser.add_argument("--count", metavar="N", type=positive_int, default=None,
                        help="exit after N reports (default: report until Ctrl-C)")
    parser.add_argument("--timeout", metavar="S", type=positive_seconds, default=None,
                        help="give up after S seconds, status 1 if --count was not reached "
                             "(default: no limit)")


def rate_report(intervals_ns, lost: int = 0) -> str:
    """The two report lines (without a final newline) for inter-arrival intervals.

    Parameters
    ----------
    intervals_ns : sequence of int, length n > 0
        Times between consecutive messages (ns).

    lost : int
        Messages that did not arrive within these intervals (their publisher's sequence
        numbers skipped them); when there are any, a third line says so.

    Returns
    -------
    str
        The mean rate 1 / mean(interval) in Hz; the least and greatest interval,
        their population standard deviation in s; and n.

    Examples
    --------
    >>> rate_report([100_000_000, 100_000_000, 200_000_000]).splitlines()
    ['average rate: 7.500', '\\tmin: 0.100s max: 0.200s std dev: 0.04714s window: 3']
    """
    n = len(intervals_ns)
    mean_ns = sum(intervals_ns) / n
    rate_hz = (1.0 / mean_ns) * 1e9 if mean_ns > 0.0 else 0.0
    std_ns = math.sqrt(sum((dt - mean_ns) ** 2 for dt in intervals_ns) / n)
    text = (f"average rate: {rate_hz:.3f}\n"
            f"\tmin: {min(intervals_ns) * 1e-9:.3f}s max: {max(intervals_ns) * 1e-9:.3f}s "
            f"std dev: {std_ns * 1e-9:.5f}s window: {n}")
    if lost:
        text += (f"\n\tlost: {lost} of {n} messages in the window ({100.0 * lost / n:.2g} %), "
                 "by the publisher's sequence numbers")
    return text


class RateMonitor:
    """Inter-arrival statistics over receive times, reported like the Jazzy topic hz.

    Parameters
    ----------
    window_size : int
        How many of the most recent intervals the statistics cover.

    Notes
    -----
    The first message only starts the clock, and so does a message received before
    the first one (the clock was reset).  The first :meth:`report` that has intervals
    to cover prints nothing but starts the report clock; from then on a report is due
    when the latest message arrived :data:`REPORT_PERIOD_NS` or more after the one the
    previous report ended with.

    Examples
    --------
    >>> m = RateMonitor(window_size=100)
    >>> reports = []
    >>> for k in range(12):                  # a message every 0.1 s
    ...     m.add(k * 100_000_000)
    ...     reports.append(m.report())
    >>> [r.splitlines() for r in reports if r is not None]
    [['average rate: 10.000', '\\tmin: 0.100s max: 0.100s std dev: 0.00000s window: 11']]
    """

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE):
        self.window_size = window_size
        self.intervals_ns: deque[int] = deque(maxlen=window_size)
        self.lost: deque[int] = deque(maxlen=window_size)  # messages missed before each interval's end
        self._first_ns: int | None = None      # receive time the clock started at
        self._latest_ns: int | None = None     # receive time of the latest message
        self._reported_ns: int | None = None   # latest message the last report covered
        self._seq: int | None = None           # the latest message's sequence number

    def add(self, now_ns: int, seq: int | None = None) -> None:
        """Record a message received (or sent) at ``now_ns`` (ns, any monotonic clock),
        with its publisher's sequence number ``seq`` when known.

        A gap of g numbers spans g intervals: each is counted at the gap's mean, and the
        g - 1 messages in it as lost. A number that does not grow starts over (a new
        publisher), as a clock that goes back does.

        >>> m = RateMonitor()
        >>> for seq in (1, 2, 5, 6):            # 3 and 4 missed; one message every 0.1 s
        ...     m.add(seq * 100_000_000, seq)
        >>> list(m.intervals_ns), sum(m.lost)
        ([100000000, 100000000, 100000000, 100000000, 100000000], 2)
        """
        gap = 1 if seq is None or self._seq is None else seq - self._seq
        if self._first_ns is None or now_ns < self._latest_ns or gap < 1:
            self._first_ns = now_ns
            self._reported_ns = None  # the reports start over on the new clock too
            self.intervals_ns.clear()
            self.lost.clear()
        else:
            span = now_ns - self._latest_ns
            # A gap wider than the window fills it: only its last window_size intervals count.
            for i in range(max(0, gap - self.window_size), gap):
                self.intervals_ns.append((span * (i + 1)) // gap - (span * i) // gap)
                self.lost.append(1 if i else 0)
        self._latest_ns = now_ns
        self._seq = seq

    def report(self) -> str | None:
        """The two report lines if a report is due, else ``None``."""
        if not self.intervals_ns:
            return None
        if self._reported_ns is None:
            self._reported_ns = self._latest_ns
            return None
        if self._latest_ns < self._reported_ns + REPORT_PERIOD_NS:
            return None
        self._reported_ns = self._latest_ns
        return rate_report(self.intervals_ns, sum(self.lost))


def main(args: argparse.Namespace) -> int:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    deadline = None if args.timeout is None else time.monotonic() + args.timeout

    def remaining() -> float | None:
        return None if deadline is None else max(0.0, deadline - time.monotonic())

    reports = 0
    with Session(args.ros_args) as session:
        topic = session.expand(args.topic_name)
        msg_class = session.wait_for_type(topic, remaining())
        if msg_class is None:
            if STOP.is_set():
                return 0
            raise ToolError(f"no publisher of {topic} within {args.timeout:g} s")

        monitor = RateMonitor(args.window_size)
        clock_ns = time.monotonic_ns
        if session.node.count_publishers(topic) == 1:
            def on_message(_serialized, info):  # the publisher's send time and number (DDS message info)
                seq, sent = info.get("publication_sequence_number"), info.get("source_timestamp")
                if seq is not None and sent:
                    monitor.add(sent, seq)
                # else: without its number and send time the message is left out; its
                # neighbours' numbers span it (never mix the send and the receive clock)
        else:
            def on_message(_serialized):
                monitor.add(clock_ns())
        session.node.create_subscription(
            msg_class, topic, on_message,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE),
            raw=True)
        spin_once = session.executor.spin_once
        while not STOP.is_set():
            left = remaining()
            if left is not None and left <= 0:
                break
            spin_once(timeout_sec=POLL_S if left is None else min(POLL_S, left))
            text = monitor.report()
            if text is not None:
                print(text, flush=True)
                reports += 1
                if args.count is not None and reports >= args.count:
                    return 0
    if STOP.is_set() or args.count is None:
        return 0
    print(f"hz: {reports} of {args.count} reports within {args.timeout:g} s", file=sys.stderr)
    return 1
