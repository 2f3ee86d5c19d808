"""Stamps and control ticks: the one rule by which a time in integer nanoseconds names a tick.

Every node stamps a message of tick k with ``epoch + k * dt`` (integer ns; plant time 0 is
the epoch, 0 on the sim clock), so a stamp names the tick it is nearest to:
:func:`tick_of` rounds ``(stamp - epoch) / dt``, in integers so no float ever moves a tick
(an exact half rounds down). The plant, the controller, run_all's monitor and every reader
of a recording use it. A time that is not a stamp but an instant something happened (the
time a recorder received a parameter change) takes effect at the first tick after it,
:func:`tick_after`.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def step_ns(dt: float) -> int:
    """A period in seconds as integer ns.

    >>> step_ns(0.001)
    1000000
    """
    return int(round(dt * NS_PER_S))


def tick_of(stamp_ns: int, epoch_ns: int, period_ns: int) -> int:
    """The control tick a stamp names: ``(stamp - epoch) / period``, rounded to the nearest
    tick (an exact half rounds down).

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


def tick_after(ns: int, epoch_ns: int, period_ns: int) -> int:
    """The first tick after the instant ``ns``: what a change received then first acts on.

    >>> tick_after(1_000_300_000, 1_000_000_000, 1_000_000), tick_after(1_001_000_000, 1_000_000_000, 1_000_000)
    (1, 2)
    """
    return (ns - epoch_ns) // period_ns + 1
