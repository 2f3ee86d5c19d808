"""What the verbs share: the session node, the parameter service calls, values and types.

Every verb runs one :class:`Session`: its own rclpy context with one hidden node
(``_dualarm_param_<pid>``) and a single-threaded executor, which calls the target node's
standard parameter services through rclpy's ``AsyncParameterClient``.  There is no daemon
with a warm graph cache, so a verb first waits (at most ``--timeout`` s) for the node to
appear in the graph.  rclpy is imported only when a session starts.
"""

from __future__ import annotations

import argparse
import difflib

# The values and their types, for the verbs; they live below the tool, for analysis too.
from ..runtime.parameter_values import TYPE_NAMES, coerce, parse_value, python_value, type_name  # noqa: F401
from ..tool.session import ToolSession
from ..runtime.lifeline import STOP
from ..tool.verbs import positive_seconds

#: Seconds a verb waits for its node to appear in the graph.  Fast DDS on loopback was
#: measured to need up to ~2.6 s to discover a running participant.
DEFAULT_TIMEOUT = 5.0

#: Seconds a service call may take once the node's services are there (the 1 kHz nodes
#: answer in the slack between ticks; a loaded CI machine is slow).
SERVICE_TIMEOUT = 20.0


class ParamError(RuntimeError):
    """A failure the user gets as one line on stderr, with exit status ``code``.

    ``code`` is 1 when the node refused or lacks what was asked, 2 when it is not there.
    """

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code


def absolute_node_name(name: str) -> str:
    """``name`` with a leading ``/``, as ros2node's ``get_absolute_node_name``.

    >>> absolute_node_name("controller"), absolute_node_name("/arm/controller")
    ('/controller', '/arm/controller')
    """
    return name if name.startswith("/") else "/" + name


def nearest(name: str, names, n: int = 3) -> str:
    """``'; nearest: a, b'`` for the names closest to ``name``, or ``''``.

    >>> nearest("controller.K_l", ["controller.K_I", "controller.k_d", "sim.dt"])
    '; nearest: controller.K_I, controller.k_d'
    """
    close = difflib.get_close_matches(name, list(names), n=n, cutoff=0.6)
    return "; nearest: " + ", ".join(close) if close else ""


# ----------------------------------------------------------------------- the session
class Session(ToolSession):
    """One rclpy context, one hidden node (``_dualarm_param_<pid>``) and its executor, for one
    verb (:class:`~dualarm_ros.tool.session.ToolSession`), with the parameter service calls.

    Parameters
    ----------
    ros_args : list of str
        ``--ros-args ...`` as given on the command line (may be empty).
    timeout : float
        Seconds to wait for a node to appear in the graph.
    """

    def __init__(self, ros_args: list[str], timeout: float = DEFAULT_TIMEOUT):
        self.timeout = timeout
        self._clients: dict = {}
        super().__init__("dualarm_param", ros_args)

    # ------------------------------------------------------------------- the graph
    def node_names(self, include_hidden: bool = False) -> list[str]:
        """The full names of the nodes in the graph, sorted (not this tool's own)."""
        names = set()
        for name, ns in self.node.get_node_names_and_namespaces():
            if include_hidden or not name.startswith("_"):
                names.add(ns.rstrip("/") + "/" + name)
        names.discard(self.node.get_fully_qualified_name())
        return sorted(names)

    def wait_for_node(self, node_name: str) -> str:
        """The absolute name of ``node_name`` once it is in the graph.

        Raises
        ------
        ParamError
            (code 2) after :attr:`timeout` s without it.
        """
        full = absolute_node_name(node_name)
        if self.spin(self.timeout, lambda: full in self.node_names(include_hidden=True)):
            return full
        if STOP.is_set():
            raise KeyboardInterrupt
        seen = self.node_names()
        raise ParamError(f"node {full} not found in the graph after {self.timeout:g} s (nodes seen: "
                         f"{', '.join(seen) if seen else 'none'}; same ROS_DOMAIN_ID and "
                         f"ROS_AUTOMATIC_DISCOVERY_RANGE?)", code=2)

    # ------------------------------------------------------------------- services
    def _client(self, node_name: str):
        from rclpy.parameter_client import AsyncParameterClient

        if node_name not in self._clients:
            client = AsyncParameterClient(self.node, node_name)
            if not self.spin(self.timeout, client.services_are_ready):
                if STOP.is_set():
                    raise KeyboardInterrupt
                raise ParamError(f"node {node_name} offers no parameter services after {self.timeout:g} s", code=2)
            self._clients[node_name] = client
        return self._clients[node_name]

    def _result(self, future, node_name: str, what: str):
        if not self.spin(SERVICE_TIMEOUT, future.done):
            if STOP.is_set():
                raise KeyboardInterrupt
            raise ParamError(f"{node_name}/{what} did not answer within {SERVICE_TIMEOUT:g} s", code=2)
        if future.result() is None:
            raise ParamError(f"calling {node_name}/{what} failed: {future.exception()}")
        return future.result()

    def list_names(self, node_name: str, prefixes: list[str] | None = None) -> list[str]:
        """The names of the parameters ``node_name`` declares, sorted."""
        future = self._client(node_name).list_parameters(prefixes=prefixes or [])
        return sorted(self._result(future, node_name, "list_parameters").result.names)

    def get_values(self, node_name: str, names: list[str]) -> list:
        """The ``ParameterValue`` of each name; empty if one of them is not declared."""
        future = self._client(node_name).get_parameters(names)
        return list(self._result(future, node_name, "get_parameters").values)

    def describe(self, node_name: str, names: list[str]) -> list:
        """The ``ParameterDescriptor`` of each name; empty if one of them is not declared."""
        future = self._client(node_name).describe_parameters(names)
        return list(self._result(future, node_name, "describe_parameters").descriptors)

    def set_values(self, node_name: str, parameters: list) -> list:
        """Set ``rcl_interfaces/msg/Parameter`` messages; each one's ``SetParametersResult``."""
        future = self._client(node_name).set_parameters(parameters)
        return list(self._result(future, node_name, "set_parameters").results)

    def undeclared(self, node_name: str, name: str) -> ParamError:
        """The error for a parameter ``name`` that ``node_name`` does not declare."""
        return ParamError(f"parameter {name!r} is not declared by {node_name}"
                          + nearest(name, self.list_names(node_name)))


# ----------------------------------------------------------------------- argument types
def add_node_arguments(parser: argparse.ArgumentParser, node_optional: bool = False) -> None:
    """``NODE`` and ``--timeout``, which every verb takes."""
    parser.add_argument("node_name", metavar="NODE", nargs="?" if node_optional else None,
                        help="name of the ROS node, with or without the leading /"
                             + (" (all nodes if omitted)" if node_optional else ""))
    parser.add_argument("--timeout", metavar="S", type=positive_seconds, default=DEFAULT_TIMEOUT,
                        help="wait S seconds for the node to appear in the graph")
