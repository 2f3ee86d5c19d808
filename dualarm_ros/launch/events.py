"""What happened during a run, as the launcher's monitor heard it: the nodes' WARN and ERROR
reports on ``/diagnostics`` and every live parameter change on ``/parameter_events``.

Pure bookkeeping (no rclpy): the monitor feeds it stamps (ns, the publishing node's clock:
wall time on the wall clock, plant time on the sim clock) and the summary turns them into
plant time (:func:`dualarm_ros.launch.summary.summarize_run`).

The nodes report at 1 Hz (and once at the end of a lockstep run), so a status that lasted
less than a second between two reports can be missed; the counts of rejected input are
cumulative, so a rejection is never missed, only dated to the report that first counted it.

>>> log = EventLog()
>>> log.status(1_000_000_000, "dualarm/controller", 0, "running", {})
>>> log.status(2_000_000_000, "dualarm/controller", 2, "stale state", {})
>>> log.status(3_000_000_000, "dualarm/controller", 0, "running", {"rejected: stale stamp": "4"})
>>> [(e["level"], e["message"], e["stamp_ns"], e.get("until_ns")) for e in log.events]
[('ERROR', 'stale state', 2000000000, 3000000000), ('WARN', 'rejected input: stale stamp: 4 (4 in all)', 3000000000, None)]
"""

from __future__ import annotations

#: diagnostic_msgs/DiagnosticStatus levels.
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}

#: At most this many events are kept; the ones after are counted (``dropped``).
MAX_EVENTS = 500

#: The key prefix under which the nodes count rejected input per reason
#: (:func:`dualarm_ros.runtime.diagnostics.status_message`).
REJECTED_PREFIX = "rejected: "


def level_number(level) -> int:
    """A DiagnosticStatus level as an int (rclpy gives a ``byte`` field as one-byte ``bytes``).

    >>> level_number(b"\\x02"), level_number(1)
    (2, 1)
    """
    if isinstance(level, (bytes, bytearray)):
        return level[0] if level else 0
    return int(level)


def level_name(level) -> str:
    """``OK``, ``WARN``, ``ERROR`` or ``STALE``."""
    n = level_number(level)
    return LEVEL_NAMES.get(n, str(n))


class EventLog:
    """The WARN/ERROR statuses, rejected-input counts and live parameter changes of a run.

    ``events``: dicts with ``stamp_ns``, ``source`` (the status name, e.g.
    ``dualarm/controller``), ``level`` (``WARN``, ``ERROR``, ``STALE``), ``message``, the
    ``last_message`` of the same kind if it changed, and, once the status went back to OK or
    changed, ``until_ns``.
    ``parameter_changes``: dicts with ``stamp_ns``, ``node``, ``name`` and ``value``.
    """

    def __init__(self):
        self.events: list[dict] = []
        self.parameter_changes: list[dict] = []
        self.dropped = 0
        self._open: dict[str, dict] = {}  # source -> its WARN/ERROR event still in force
        self._rejected: dict[tuple[str, str], int] = {}

    def _add(self, event: dict) -> dict | None:
        if len(self.events) >= MAX_EVENTS:
            self.dropped += 1
            return None
        self.events.append(event)
        return event

    def status(self, stamp_ns: int, source: str, level, message: str, values: dict) -> None:
        """One DiagnosticStatus as reported at ``stamp_ns``.

        A report of the same level whose message differs only in its numbers ("none new
        for 730 ms", then "for 1732 ms") continues the event in force (its ``last_message``).
        """
        n = level_number(level)
        cur = self._open.get(source)
        if cur is not None and n > 0 and cur["level"] == level_name(n) and same_kind(cur["message"], message):
            if message != cur["message"]:
                cur["last_message"] = message
        elif cur is not None:
            cur["until_ns"] = int(stamp_ns)
            del self._open[source]
            cur = None
        if n > 0 and cur is None:
            ev = self._add({"stamp_ns": int(stamp_ns), "source": source, "level": level_name(n),
                            "message": message})
            if ev is not None:
                self._open[source] = ev
        for key, value in values.items():
            if key.startswith(REJECTED_PREFIX):
                self._rejected_count(stamp_ns, source, key[len(REJECTED_PREFIX):], value)

    def _rejected_count(self, stamp_ns: int, source: str, reason: str, value) -> None:
        try:
            total = int(value)
        except (TypeError, ValueError):
            return
        before = self._rejected.get((source, reason), 0)
        if total > before:
            self._rejected[(source, reason)] = total
            self._add({"stamp_ns": int(stamp_ns), "source": source, "level": "WARN",
                       "message": f"rejected input: {reason}: {total - before} ({total} in all)", "count": total})

    def parameter_change(self, stamp_ns: int, node: str, name: str, value) -> None:
        """A parameter ``name`` of ``node`` set to ``value`` while the graph ran."""
        self.parameter_changes.append({"stamp_ns": int(stamp_ns), "node": node, "name": name,
                                       "value": plain(value)})


def same_kind(a: str, b: str) -> bool:
    """Two status messages that differ in their numbers only.

    >>> same_kind("stale state (none new for 730 ms)", "stale state (none new for 1732 ms)")
    True
    >>> same_kind("tick 12 not commanded: stale stamp", "tick 40 not commanded: torque out of range computed")
    False
    """
    import re

    digits = re.compile(r"[-+]?[0-9][0-9.e+-]*")
    return digits.sub("#", a) == digits.sub("#", b)


def plain(value):
    """A parameter value as JSON takes it: arrays as lists.

    >>> import array
    >>> plain(array.array("d", [1.0, 2.5])), plain(0.5), plain("tanh")
    ([1.0, 2.5], 0.5, 'tanh')
    """
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return [plain(v) for v in value]
    except TypeError:
        return str(value)
