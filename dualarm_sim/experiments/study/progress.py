"""The progress of a study on stderr: a bar on a terminal, a plain line now and then otherwise.

Both show the runs done, the rate (runs per wall second, and simulated seconds per wall
second) and the time left at that rate, counted from this invocation's start: a resumed
study's earlier rows count as done but not in the rate.

>>> import io
>>> p = Progress(10, done=4, stream=io.StringIO(), clock=iter([0.0, 2.0, 2.0]).__next__)
>>> p.update(2, 20.0)
>>> p.line()
'study: 6/10 runs (60 %), 1.0 runs/s, 10 simulated s per s, 4 s left'
"""

from __future__ import annotations

import sys
import time


def _duration(s: float) -> str:
    if s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s} s"


class Progress:
    """Progress of ``total`` runs, ``done`` of them before this invocation.

    Parameters
    ----------
    total, done : int
    stream : file, default sys.stderr
    every : float
        Seconds between plain lines when ``stream`` is not a terminal (s).
    clock : callable
        Returns seconds; ``time.monotonic`` unless a test gives another.
    """

    WIDTH = 30

    def __init__(self, total: int, done: int = 0, stream=None, every: float = 10.0, clock=time.monotonic,
                 label: str = "study"):
        self.total, self.done0, self.done = total, done, done
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every, self.clock, self.label = every, clock, label
        self.t0 = clock()
        self.sim_s = 0.0
        self._last = -float("inf")

    def line(self) -> str:
        """The current state as one line of text."""
        wall = max(self.clock() - self.t0, 1e-9)
        new = self.done - self.done0
        rate = new / wall
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (f"{self.label}: {self.done}/{self.total} runs ({pct:.0f} %), {rate:.1f} runs/s, "
                f"{self.sim_s / wall:.0f} simulated s per s, {_duration(left)} left")

    def update(self, runs: int, simulated_s: float) -> None:
        """``runs`` more runs done, standing for ``simulated_s`` simulated seconds."""
        self.done += runs
        self.sim_s += simulated_s
        now = self.clock()
        if self.tty:
            if now - self._last >= 0.1 or self.done >= self.total:
                filled = int(self.WIDTH * self.done / max(self.total, 1))
                bar = "#" * filled + "." * (self.WIDTH - filled)
                self.stream.write(f"\r[{bar}] {self.line()}\x1b[K")
                self.stream.flush()
                self._last = now
        elif now - self._last >= self.every:
            if self._last > -float("inf"):  # not at the very first row: a line per period
                self.stream.write(self.line() + "\n")
                self.stream.flush()
            self._last = now

    def close(self) -> None:
        """End the bar's line (a terminal) or print the last state (otherwise)."""
        if self.tty:
            self.stream.write("\n")
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()
