"""The private rclpy API the lean loops rely on, in one place.

rclpy's executors cost about 200 µs of Python per received message here, so the nodes'
deadline loop (:mod:`dualarm_ros.runtime.loop`) and the recorder wait on a persistent rcl
wait set and take messages straight from the subscription handles. Neither is public
rclpy API: ``rclpy.impl.implementation_singleton.rclpy_implementation.WaitSet`` and the
handle's ``take_message``. This module is the only one that touches them, and it checks
at import that the installed rclpy is the series they were written against, so an
upgrade fails here, with a clear message, instead of deep inside a 1 kHz loop.
"""

from __future__ import annotations

import importlib.metadata

#: The rclpy series this module was written and measured against (ROS 2 Jazzy).
RCLPY_SERIES = (7, 1)


class UnsupportedRclpy(ImportError):
    """The installed rclpy is not the series this module was written for."""


def check_version(version: str) -> None:
    """Raise :class:`UnsupportedRclpy` unless ``version`` is of :data:`RCLPY_SERIES`.

    >>> check_version("7.1.5")
    >>> check_version("8.0.0")
    Traceback (most recent call last):
    ...
    dualarm_ros.runtime.rcl.UnsupportedRclpy: rclpy 8.0.0 is installed, but dualarm_ros.runtime.rcl uses private rclpy API (the rcl wait set, take_message) written for rclpy 7.1.x (ROS 2 Jazzy); check that API in the new rclpy and update RCLPY_SERIES
    """
    try:
        series = tuple(int(p) for p in version.split(".")[:2])
    except ValueError:
        series = None
    if series != RCLPY_SERIES:
        want = ".".join(str(p) for p in RCLPY_SERIES)
        raise UnsupportedRclpy(
            f"rclpy {version} is installed, but dualarm_ros.runtime.rcl uses private rclpy API "
            f"(the rcl wait set, take_message) written for rclpy {want}.x (ROS 2 Jazzy); check that "
            "API in the new rclpy and update RCLPY_SERIES")


check_version(importlib.metadata.version("rclpy"))

from rclpy.impl.implementation_singleton import rclpy_implementation as _impl  # noqa: E402


class SubscriptionWaitSet:
    """A persistent rcl wait set over a fixed list of subscription handles.

    :meth:`wait` blocks in C (the GIL released) until one of them has a message or the
    timeout passes, and returns the set of ready handle pointers (``handle.pointer``).
    Build a new one when the subscriptions change.
    """

    __slots__ = ("_handles", "_ws")

    def __init__(self, handles, context_handle):
        self._handles = list(handles)
        self._ws = _impl.WaitSet(len(self._handles), 0, 0, 0, 0, 0, context_handle)

    def wait(self, timeout_ns: int):
        ws = self._ws
        ws.clear_entities()
        for h in self._handles:
            ws.add_subscription(h)
        ws.wait(timeout_ns)
        return ws.get_ready_entities("subscription")


def taker(subscription_handle):
    """``take(msg_type, raw) -> (message, info) | None`` for one subscription handle.

    ``info`` holds ``source_timestamp``, ``received_timestamp``,
    ``publication_sequence_number`` and ``reception_sequence_number``; with ``raw`` the
    message is the serialized CDR ``bytes``. Bind it once, outside the hot loop.
    """
    return subscription_handle.take_message
