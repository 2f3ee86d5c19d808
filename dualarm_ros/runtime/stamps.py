"""Stamps and ticks: message times as integer nanoseconds, and the control tick they name."""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


def duration_to_ns(d) -> int:
    return d.sec * NS_PER_S + d.nanosec


def step_ns(dt: float) -> int:
    return int(round(dt * NS_PER_S))


def tick_of(stamp_ns: int, epoch_ns: int, period_ns: int) -> int:
    """The control tick a stamp names: ``(stamp - epoch) / period``, rounded to the nearest
    tick (an exact half rounds down), in integers so no float ever moves a tick.

    >>> tick_of(1_500_000_000, 1_000_000_000, 1_000_000)
    500
    >>> tick_of(1_000_000_400, 1_000_000_000, 1_000_000), tick_of(999_999_600, 1_000_000_000, 1_000_000)
    (0, 0)
    >>> tick_of(1_000_500_000, 1_000_000_000, 1_000_000), tick_of(1_000_500_001, 1_000_000_000, 1_000_000)
    (0, 1)
    """
    k, rem = divmod(stamp_ns - epoch_ns, period_ns)
    if rem > period_ns // 2:
        k += 1
    return k
