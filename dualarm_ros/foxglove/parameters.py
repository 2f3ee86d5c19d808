"""The Parameters capability: Foxglove's parameter panel on the graph nodes' ROS parameters.

A Foxglove parameter name is the node's fully qualified name, a dot, and the ROS
parameter's name, as foxglove_bridge names them::

    /controller.controller.K_I   ->  node /controller, parameter controller.K_I
    /plant.sim.dt                ->  node /plant, parameter sim.dt

A ROS node name holds no dot, so the first dot ends it. Gets and sets go through each
node's own ``rcl_interfaces`` services (``list_parameters``, ``get_parameters``,
``set_parameters``), as ``ros2 param`` and ``python -m dualarm_ros.param`` do: a set is
validated by the node itself (``runtime/parameters.py``: the schema's ranges and types),
and a refusal's reason is sent to the client as an error status
(``/controller.controller.K_I = -1.0 refused by /controller: ...``), the value read back
unchanged. A whole number sent for a floating-point parameter is set as that float.
"""

from __future__ import annotations

import threading

#: How long one service call may take (s): a node that does not answer is skipped.
CALL_TIMEOUT_S = 3.0


class ParameterNameError(ValueError):
    """A Foxglove parameter name that names no node (``/node.param`` expected)."""


def split_name(qualified: str) -> tuple[str, str]:
    """``/controller.controller.K_I`` -> ``('/controller', 'controller.K_I')``.

    >>> split_name("/controller.controller.K_I")
    ('/controller', 'controller.K_I')
    >>> split_name("/ns/plant.sim.dt")
    ('/ns/plant', 'sim.dt')
    >>> split_name("controller.K_I")
    Traceback (most recent call last):
    ...
    dualarm_ros.foxglove.parameters.ParameterNameError: parameter name 'controller.K_I' names no node: expected /<node>.<parameter>, e.g. /controller.controller.K_I
    """
    node, sep, param = qualified.partition(".")
    if not (node.startswith("/") and sep and param and len(node) > 1):
        raise ParameterNameError(f"parameter name {qualified!r} names no node: expected /<node>.<parameter>, "
                                 "e.g. /controller.controller.K_I")
    return node, param


def qualify(node: str, param: str) -> str:
    """The Foxglove name of ``param`` on ``node`` (the inverse of :func:`split_name`)."""
    return f"{node}.{param}"


def to_foxglove(name: str, value):
    """A ``foxglove.Parameter`` from an ``rcl_interfaces/msg/ParameterValue``."""
    from foxglove import Parameter, ParameterType
    from rcl_interfaces.msg import ParameterType as T

    t = value.type
    if t == T.PARAMETER_DOUBLE:
        return Parameter(name, value=float(value.double_value), type=ParameterType.Float64)
    if t == T.PARAMETER_DOUBLE_ARRAY:
        return Parameter(name, value=[float(v) for v in value.double_array_value], type=ParameterType.Float64Array)
    if t == T.PARAMETER_BYTE_ARRAY:
        return Parameter(name, value=bytes(b[0] if isinstance(b, bytes) else b for b in value.byte_array_value),
                         type=ParameterType.ByteArray)
    native = {T.PARAMETER_BOOL: lambda: bool(value.bool_value),
              T.PARAMETER_INTEGER: lambda: int(value.integer_value),
              T.PARAMETER_STRING: lambda: str(value.string_value),
              T.PARAMETER_BOOL_ARRAY: lambda: [bool(v) for v in value.bool_array_value],
              T.PARAMETER_INTEGER_ARRAY: lambda: [int(v) for v in value.integer_array_value],
              T.PARAMETER_STRING_ARRAY: lambda: [str(v) for v in value.string_array_value]}.get(t)
    return Parameter(name, value=native() if native else None)


def to_ros(value, current_type: int):
    """An ``rcl_interfaces/msg/ParameterValue`` for a client's ``value``.

    The current type decides between an integer and a float, so ``60`` sets a float
    parameter to ``60.0``; any other mismatch is left to the node, which refuses it.
    """
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue

    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = T.PARAMETER_BOOL, value
    elif isinstance(value, int) and current_type != T.PARAMETER_DOUBLE:
        v.type, v.integer_value = T.PARAMETER_INTEGER, value
    elif isinstance(value, (int, float)):
        v.type, v.double_value = T.PARAMETER_DOUBLE, float(value)
    elif isinstance(value, str):
        v.type, v.string_value = T.PARAMETER_STRING, value
    elif isinstance(value, (bytes, bytearray)):
        v.type, v.byte_array_value = T.PARAMETER_BYTE_ARRAY, [bytes([b]) for b in value]
    elif isinstance(value, list):
        _array(v, value, current_type)
    else:
        raise ValueError(f"a value of type {type(value).__name__} cannot be a ROS parameter")
    return v


def _array(v, items: list, current_type: int) -> None:
    from rcl_interfaces.msg import ParameterType as T

    if current_type == T.PARAMETER_DOUBLE_ARRAY or any(isinstance(x, float) for x in items):
        v.type, v.double_array_value = T.PARAMETER_DOUBLE_ARRAY, [float(x) for x in items]
    elif all(isinstance(x, bool) for x in items):
        v.type, v.bool_array_value = T.PARAMETER_BOOL_ARRAY, items
    elif all(isinstance(x, int) for x in items):
        v.type, v.integer_array_value = T.PARAMETER_INTEGER_ARRAY, items
    else:
        v.type, v.string_array_value = T.PARAMETER_STRING_ARRAY, [str(x) for x in items]


class GraphParameters:
    """Every graph node's parameters through its services, from a node of the bridge's own.

    ``node`` is spun by an executor in a thread of its own (:meth:`start`), so the
    sdk's callback threads can wait on a call's future.

    Parameters
    ----------
    node : rclpy.node.Node
        The bridge's parameter client node.
    exclude : set of str
        Fully qualified names of nodes not shown (the bridge's own).
    """

    def __init__(self, node, exclude: set[str]):
        from rclpy.executors import SingleThreadedExecutor

        self.node = node
        self.exclude = set(exclude)
        self.subscribed: set[str] = set()
        self.on_change = None  # callable(list of foxglove.Parameter): subscribed values that changed
        self._clients: dict[tuple[str, str], object] = {}
        self._lock = threading.Lock()
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._thread = threading.Thread(target=self._spin, name="foxglove-parameters", daemon=True)

    def start(self) -> None:
        """Follow ``/parameter_events`` (for subscribed names) and start answering."""
        from rcl_interfaces.msg import ParameterEvent

        self.node.create_subscription(ParameterEvent, "/parameter_events", self._on_event, 100)
        self._thread.start()

    def stop(self) -> None:
        """Stop answering: the executor ends, its thread joins (before rclpy shuts down)."""
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=2.0)

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # the context shut down: the process is stopping
            pass

    def nodes(self) -> list[str]:
        """Fully qualified names of the graph's nodes, hidden (``_``) and excluded ones left out."""
        out = []
        for name, ns in self.node.get_node_names_and_namespaces():
            full = (ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name
            if not name.startswith("_") and full not in self.exclude:
                out.append(full)
        return sorted(set(out))

    def _call(self, node: str, service: str, request):
        from rcl_interfaces import srv

        srv_type = {"list_parameters": srv.ListParameters, "get_parameters": srv.GetParameters,
                    "set_parameters": srv.SetParameters}[service]
        with self._lock:
            client = self._clients.get((node, service))
            if client is None:
                client = self.node.create_client(srv_type, f"{node}/{service}")
                self._clients[(node, service)] = client
        if not client.wait_for_service(timeout_sec=CALL_TIMEOUT_S):
            return None
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(CALL_TIMEOUT_S):
            future.cancel()
            return None
        return future.result()

    def _get_node(self, node: str, names: list[str] | None):
        """``{name: rcl ParameterValue}`` of ``node`` (all of them when ``names`` is None)."""
        from rcl_interfaces.srv import GetParameters, ListParameters

        if names is None:
            listed = self._call(node, "list_parameters", ListParameters.Request())
            if listed is None:
                return {}
            names = list(listed.result.names)
        got = self._call(node, "get_parameters", GetParameters.Request(names=names))
        if got is not None and len(got.values) == len(names):
            return dict(zip(names, got.values))
        if got is None or len(names) == 1:
            return {}
        # rclpy answers nothing at all when one name cannot be read (a parameter declared
        # with a type and no value): ask for each, leaving that one out.
        out = {}
        for name in names:
            out.update(self._get_node(node, [name]))
        return out

    def get(self, names: list[str]) -> list:
        """Foxglove parameters for ``names`` (qualified); every node's when ``names`` is empty."""
        from rcl_interfaces.msg import ParameterType as T

        by_node: dict[str, list[str] | None] = {}
        if not names:
            by_node = {n: None for n in self.nodes()}
        for q in names:
            try:
                node, param = split_name(q)
            except ParameterNameError:
                continue
            by_node.setdefault(node, []).append(param)
        out = []
        for node, params in by_node.items():
            for param, value in self._get_node(node, params).items():
                if value.type != T.PARAMETER_NOT_SET:
                    out.append(to_foxglove(qualify(node, param), value))
        return out

    def set(self, params: list) -> tuple[list, list[str]]:
        """Set each (qualified) parameter on its node; returns the values read back and the refusals."""
        from rcl_interfaces.msg import Parameter as RosParameter
        from rcl_interfaces.srv import SetParameters

        refused = []
        for p in params:
            try:
                node, name = split_name(p.name)
                current = self._get_node(node, [name]).get(name)
                if current is None:
                    raise ValueError(f"node {node} did not answer")
                value = to_ros(p.get_value(), current.type)
            except ValueError as err:
                refused.append(f"{p.name}: {err}")
                continue
            res = self._call(node, "set_parameters", SetParameters.Request(
                parameters=[RosParameter(name=name, value=value)]))
            if res is None:
                refused.append(f"{p.name} = {p.get_value()!r}: node {node} did not answer")
            elif not res.results[0].successful:
                refused.append(f"{p.name} = {p.get_value()!r} refused by {node}: {res.results[0].reason}")
        return self.get([p.name for p in params]), refused

    def _on_event(self, event) -> None:
        if not self.subscribed or self.on_change is None:
            return
        changed = [to_foxglove(qualify(event.node, p.name), p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if qualify(event.node, p.name) in self.subscribed]
        if changed:
            self.on_change(changed)
