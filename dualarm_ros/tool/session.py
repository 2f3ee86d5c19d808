"""One rclpy context, one hidden node and its executor, for one verb of a tool.

Each verb of ``topic`` and ``param`` runs one session (a subclass adds what the tool asks
of the graph). There is no daemon with a warm graph cache, so a verb that needs the graph
spins a while first. rclpy is imported only when a session starts.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from ..runtime.lifeline import POLL_S, STOP
from ..runtime.shm_ports import clear_before_init


class ToolSession:
    """One rclpy context and one hidden node ``_<name>_<pid>`` with a single-threaded executor.

    Parameters
    ----------
    name : str
        The tool's name (``dualarm_topic``): rclpy's program name and, with a leading ``_``
        and the pid, the hidden node's.
    ros_args : list of str
        ``--ros-args ...`` as given on the command line (may be empty).

    Notes
    -----
    rclpy installs no signal handlers here: SIGINT and SIGTERM set
    :data:`~dualarm_ros.runtime.lifeline.STOP`, and every wait looks at it at least every
    :data:`~dualarm_ros.runtime.lifeline.POLL_S` seconds.
    """

    def __init__(self, name: str, ros_args: list[str]):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.context = Context()
        clear_before_init(name)
        rclpy.init(args=[name, *ros_args], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = self.executor = None
        try:
            # no parameter or type-description services: nothing would ever call them
            self.node = rclpy.create_node(
                f"_{name}_{os.getpid()}", context=self.context, start_parameter_services=False,
                parameter_overrides=[Parameter("start_type_description_service", value=False)],
                automatically_declare_parameters_from_overrides=True)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut the context down; safe to call twice."""
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=0.5)
            self.executor = None
        if self.node is not None:
            self.node.destroy_node()
            self.node = None
        self._rclpy.try_shutdown(context=self.context)

    def spin(self, duration: float | None = None, until: Callable[[], bool] | None = None) -> bool:
        """Run callbacks until ``until()`` holds, ``duration`` s passed, or a stop request.

        Parameters
        ----------
        duration : float, optional
            Seconds; ``None`` for no limit.
        until : callable, optional
            Looked at before the first callback and after each one.

        Returns
        -------
        bool
            Whether ``until()`` held in the end.
        """
        deadline = None if duration is None else time.monotonic() + duration
        done = until if until is not None else (lambda: False)
        while not STOP.is_set() and not done():
            wait = POLL_S if deadline is None else min(POLL_S, deadline - time.monotonic())
            if wait <= 0:
                break
            self.executor.spin_once(timeout_sec=wait)
        return bool(done())
