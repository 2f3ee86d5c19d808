"""Stamps of rclpy messages as integer nanoseconds (the tick a stamp names: :mod:`dualarm_sim.ticks`)."""

from __future__ import annotations

from dualarm_sim.ticks import NS_PER_S


def stamp_to_ns(stamp) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


def duration_to_ns(d) -> int:
    return d.sec * NS_PER_S + d.nanosec
