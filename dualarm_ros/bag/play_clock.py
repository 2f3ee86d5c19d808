"""``bag play``'s clock: when each message is due on the wall clock, and how late it left.

:class:`Schedule` maps bag time to wall time at a rate, paused or not; :class:`Lateness`
keeps send time minus due time of every message played (the last line ``play`` prints).
"""

from __future__ import annotations

import array
import math

#: Lateness histogram: 1 us bins up to 100 ms; later ones count in the last bin.
_BINS = 100_000


class Schedule:
    """Bag time against wall time: ``bag_ns = anchor_bag + (wall - anchor_wall) * rate``, frozen while paused."""

    def __init__(self, rate: float, bag_ns: int, wall_ns: int, paused: bool = False):
        self.rate = rate
        self.anchor_bag, self.anchor_wall = bag_ns, wall_ns
        self.paused = paused

    def bag_now(self, wall_ns: int) -> int:
        if self.paused:
            return self.anchor_bag
        return self.anchor_bag + int((wall_ns - self.anchor_wall) * self.rate)

    def due(self, log_ns: int) -> int | None:
        """The wall time (ns) a message of log time ``log_ns`` is due; None while paused."""
        if self.paused:
            return None
        return self.anchor_wall + int((log_ns - self.anchor_bag) / self.rate)

    def pause(self, wall_ns: int) -> None:
        if not self.paused:
            self.anchor_bag = self.bag_now(wall_ns)
            self.paused = True

    def resume(self, wall_ns: int) -> None:
        if self.paused:
            self.anchor_wall = wall_ns
            self.paused = False

    def restart(self, bag_ns: int, wall_ns: int) -> None:
        self.anchor_bag, self.anchor_wall = bag_ns, wall_ns

    def set_rate(self, rate: float, wall_ns: int) -> None:
        """Play on at ``rate`` from the bag time reached at ``wall_ns`` (no jump, no lost message)."""
        if not self.paused:
            self.anchor_bag, self.anchor_wall = self.bag_now(wall_ns), wall_ns
        self.rate = rate


class Lateness:
    """Send time minus due time of every message: a 1 us histogram and the exact maximum."""

    def __init__(self):
        self.bins = array.array("q", bytes(8 * (_BINS + 1)))
        self.count = 0
        self.max_ns = 0

    def add(self, late_ns: int) -> None:
        late_ns = max(0, late_ns)
        self.bins[min(late_ns // 1000, _BINS)] += 1
        self.count += 1
        if late_ns > self.max_ns:
            self.max_ns = late_ns

    def percentile_ms(self, q: float) -> float:
        """The ``q`` percentile (0-100) in ms, to the bin (1 us)."""
        if not self.count:
            return 0.0
        rank, seen = math.ceil(q / 100 * self.count), 0
        for i, n in enumerate(self.bins):
            seen += n
            if seen >= max(rank, 1):
                return i / 1000
        return _BINS / 1000

    def text(self) -> str:
        return (f"sent p50 {self.percentile_ms(50):.3f} ms, p99 {self.percentile_ms(99):.3f} ms, "
                f"max {self.max_ns / 1e6:.3f} ms after their due times")
