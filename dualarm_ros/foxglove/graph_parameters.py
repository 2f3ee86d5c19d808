"""Every graph node's ROS parameters, read and set through its own services.

Gets and sets go through each node's own ``rcl_interfaces`` services (``list_parameters``,
``get_parameters``, ``set_parameters``), as ``ros2 param`` and ``python -m dualarm_ros.param``
do: a set is validated by the node itself (``runtime/parameters.py``: the schema's ranges
and types), and a refusal's reason comes back with the value read back unchanged. The
calls are made from a node of the bridge's own, spun by its own executor on a thread of its
own, and waited for on the fetch threads and the callers' threads (:class:`GraphParameters`).

Only the graph's own nodes (``launch/children.GRAPH_NODES``: the nodes run_all starts) are
read, and only through them are service clients made (one per node and service, so a request
naming other nodes creates none); a set goes only to one of them and only to a parameter of
the schema (:func:`.param_values.schema_parameter`), which the node then validates.

A fetch of a node reads every parameter (``list_parameters``, then ``get_parameters``), each
call for up to :data:`CALL_TIMEOUT_S` (the 1 kHz nodes answer in the slack between ticks,
seconds late on a loaded machine); one fetch per node is under way at a time, and a caller
waits for it at most as long as it says, but not for a node that did not answer its last
fetch. The values last read are kept, current by ``/parameter_events``, and listed first
for the parameters a node lets change (not read-only, as its ``describe_parameters`` says,
read once per node: the controller's gains), then the rest, each part by node and name.
"""

from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import wait as wait_futures

from ..launch.children import GRAPH_NODES
from .param_values import qualify, schema_parameter, to_ros

#: How long one service call may take (s): the param tool's allowance for the 1 kHz nodes.
CALL_TIMEOUT_S = 20.0
#: Threads fetching nodes.
FETCH_THREADS = 8
#: How often the graph is looked at for nodes not read yet (s).
WARM_EVERY_S = 2.0


class GraphParameters:
    """Every graph node's parameters through its services, from a node of the bridge's own.

    ``node`` is spun by an executor in a thread of its own (:meth:`start`); the calls are
    made, and waited for, on the fetch threads and the callers' threads, never on it. The
    values read are kept (:meth:`values`) and followed on ``/parameter_events``; every change
    seen either way goes to :attr:`on_change` (a list of ``(qualified name, ParameterValue)``).

    Parameters
    ----------
    node : rclpy.node.Node
        The bridge's parameter client node.
    exclude : set of str
        Fully qualified names of nodes not shown (the bridge's own).
    graph_nodes : iterable of str
        The only nodes read and written (fully qualified names).
    """

    def __init__(self, node, exclude: set[str], graph_nodes=GRAPH_NODES):
        from rclpy.executors import SingleThreadedExecutor

        self.node = node
        self.exclude = set(exclude)
        self.graph_nodes = frozenset(graph_nodes) - self.exclude
        self.on_change = None
        self._clients: dict[tuple[str, str], object] = {}
        self._lock = threading.Lock()
        self._values: dict[str, dict] = {}         # node -> {name: ParameterValue}, as last read
        self._unreadable: dict[str, set] = {}      # node -> names declared without a value
        self._writable: dict[str, set] = {}        # node -> names not read-only (described once)
        self._read_only: dict[str, set] = {}
        self._fetching: dict[str, object] = {}     # node -> the Future of its fetch under way
        self._silent: set[str] = set()             # nodes whose last fetch got no answer
        self._stopping = threading.Event()
        self._waits: set[threading.Event] = set()  # calls being waited for (woken by stop)
        self._pool = ThreadPoolExecutor(FETCH_THREADS, thread_name_prefix="foxglove-fetch")
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._thread = threading.Thread(target=self._spin, name="foxglove-parameters", daemon=True)

    def start(self) -> None:
        """Follow ``/parameter_events``, start answering, and read each node once it appears
        (so that the first request is answered from values already read)."""
        from rcl_interfaces.msg import ParameterEvent

        self.node.create_subscription(ParameterEvent, "/parameter_events", self._on_event, 100)
        self.node.create_timer(WARM_EVERY_S, self._warm)
        self._thread.start()

    def stop(self) -> None:
        """Stop answering: the calls waited for return None, the fetches not started are
        dropped, the executor ends, its thread joins."""
        self._stopping.set()
        with self._lock:
            for done in self._waits:
                done.set()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=2.0)

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # the context shut down: the process is stopping
            pass

    def _warm(self) -> None:
        with self._lock:
            known = set(self._values) | set(self._fetching) | self._silent
        new = [n for n in self.nodes() if n not in known]
        if new:
            self.fetch(new, 0.0)  # started, not waited for: this is the executor's thread

    def nodes(self) -> list[str]:
        """Fully qualified names of the graph's nodes (:attr:`graph_nodes`) now in the graph."""
        out = []
        for name, ns in self.node.get_node_names_and_namespaces():
            full = (ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name
            if full in self.graph_nodes:
                out.append(full)
        return sorted(set(out))

    # ------------------------------------------------------------------ service calls
    def _call(self, node: str, service: str, request, timeout: float = CALL_TIMEOUT_S):
        """The node's answer, or None if it gave none within ``timeout`` (blocks the caller);
        None at once, with no client made, for a node not of the graph."""
        from rcl_interfaces import srv

        if node not in self.graph_nodes:
            return None

        srv_type = {"list_parameters": srv.ListParameters, "get_parameters": srv.GetParameters,
                    "set_parameters": srv.SetParameters, "describe_parameters": srv.DescribeParameters}[service]
        end = time.monotonic() + timeout
        done = threading.Event()
        with self._lock:
            if self._stopping.is_set():
                return None
            client = self._clients.get((node, service))
            if client is None:
                client = self.node.create_client(srv_type, f"{node}/{service}")
                self._clients[(node, service)] = client
            self._waits.add(done)
        try:
            while not client.service_is_ready():  # discovered late, or gone
                if done.wait(min(0.1, max(end - time.monotonic(), 0.0))) or time.monotonic() >= end:
                    return None
            future = client.call_async(request)
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(max(end - time.monotonic(), 0.0)) or not future.done():
                future.cancel()
                client.remove_pending_request(future)
                return None
            return future.result()
        finally:
            with self._lock:
                self._waits.discard(done)

    def _read(self, node: str, names: list[str]):
        """``{name: ParameterValue}`` of those of ``names`` that have a value; None if the
        node did not answer."""
        from rcl_interfaces.srv import GetParameters

        if not names:
            return {}
        got = self._call(node, "get_parameters", GetParameters.Request(names=names))
        if got is None:
            return None
        if len(got.values) == len(names):
            return dict(zip(names, got.values))
        if len(names) == 1:
            return {}
        # rclpy answers no value at all when one name cannot be read (a parameter declared
        # with a type and no value): halve the list until that one is alone.
        half = len(names) // 2
        first = self._read(node, names[:half])
        second = None if first is None else self._read(node, names[half:])
        if second is None:
            return None
        return {**first, **second}

    def _fetch(self, node: str) -> bool:
        """Read every parameter of ``node`` (and, once, which of them are not read-only);
        whether it answered."""
        from rcl_interfaces.srv import DescribeParameters, ListParameters

        listed = self._call(node, "list_parameters", ListParameters.Request())
        got = None
        if listed is not None:
            names = sorted(listed.result.names)
            with self._lock:
                skip = self._unreadable.get(node, set())
                described = set(names) <= self._writable.get(node, set()) | self._read_only.get(node, set())
            got = self._read(node, [n for n in names if n not in skip])
            if got is not None and not described:
                d = self._call(node, "describe_parameters", DescribeParameters.Request(names=names))
                if d is not None and len(d.descriptors) == len(names):
                    with self._lock:
                        self._writable[node] = {n for n, x in zip(names, d.descriptors) if not x.read_only}
                        self._read_only[node] = set(names) - self._writable[node]
        if got is None:
            if node not in self._silent and not self._stopping.is_set():
                print(f"foxglove: {node}'s parameter services did not answer within {CALL_TIMEOUT_S:g} s; "
                      "it is answered with the values last read", file=sys.stderr, flush=True)
            self._silent.add(node)
            return False
        self._silent.discard(node)
        with self._lock:
            old = self._values.get(node, {})
            self._values[node] = got
            self._unreadable[node] = set(names) - set(got)
        self._changed([(qualify(node, n), v) for n, v in got.items() if old.get(n) != v])
        return True

    def _fetch_done(self, node: str) -> bool:
        try:
            return self._fetch(node)
        except Exception as err:
            if not self._stopping.is_set():  # else the node was destroyed mid-call: stopping
                print(f"foxglove: reading {node}'s parameters failed: {err}", file=sys.stderr, flush=True)
            return False
        finally:
            with self._lock:
                self._fetching.pop(node, None)

    def fetch(self, nodes: list[str], timeout: float) -> list[str]:
        """Read ``nodes`` (at once, one fetch per node under way); wait at most ``timeout``,
        but not for a node that did not answer its last fetch (its values are the last read).
        Returns the nodes not read by then (their fetches go on)."""
        futures = {}
        with self._lock:
            for node in [n for n in nodes if n in self.graph_nodes]:
                if self._stopping.is_set():
                    break
                f = self._fetching.get(node)
                if f is None:
                    try:
                        f = self._pool.submit(self._fetch_done, node)
                    except RuntimeError:  # stopping
                        break
                    self._fetching[node] = f
                futures[node] = f
            awaited = [f for n, f in futures.items() if n not in self._silent]
        done, _ = wait_futures(awaited, timeout=timeout)
        return [n for n, f in futures.items() if f not in done or not f.result()]

    def values(self, nodes: list[str]) -> list[tuple[str, object]]:
        """``(qualified name, ParameterValue)`` of every parameter last read from ``nodes``:
        first those a node lets change (not read-only: the controller's gains), then the
        rest, each part by node and name. (Lichtblick's panel lists them in this order.)"""
        with self._lock:
            items = [(node not in self._writable or n not in self._writable[node], node, n, v)
                     for node in nodes for n, v in self._values.get(node, {}).items()]
        return [(qualify(node, n), v) for _, node, n, v in sorted(items, key=lambda x: x[:3])]

    def forget(self, keep: list[str]) -> None:
        """Drop what was read from the nodes not in ``keep`` (gone from the graph)."""
        with self._lock:
            for node in [n for n in self._values if n not in keep]:
                del self._values[node]
                for d in (self._unreadable, self._writable, self._read_only):
                    d.pop(node, None)
            self._silent &= set(keep)

    def set(self, node: str, name: str, value) -> tuple[object, str | None]:
        """Set ``name`` on ``node`` to the client's ``value``: ``(the value read back or None,
        why it was refused or None)``."""
        from rcl_interfaces.msg import Parameter as RosParameter
        from rcl_interfaces.srv import SetParameters

        if node not in self.graph_nodes:
            return None, (f"node {node} is not one of the graph's nodes (allowed: "
                          f"{', '.join(sorted(self.graph_nodes))})")
        with self._lock:
            current = self._values.get(node, {}).get(name)
        if not schema_parameter(name):
            return current, f"{name} is not a parameter of the schema (dualarm_sim/params/scenario.py): not set"
        if current is None:
            current = (self._read(node, [name]) or {}).get(name)
        if current is None:
            return None, f"node {node} has no readable parameter {name} (or did not answer)"
        try:
            ros_value = to_ros(value, current.type)
        except ValueError as err:
            return current, str(err)
        res = self._call(node, "set_parameters", SetParameters.Request(
            parameters=[RosParameter(name=name, value=ros_value)]))
        why = None
        if res is None:
            why = f"node {node} did not answer within {CALL_TIMEOUT_S:g} s"
        elif not res.results[0].successful:
            why = f"refused by {node}: {res.results[0].reason}"
        back = self._read(node, [name])
        if back is None or name not in back:
            return None, why or f"node {node} did not answer the read-back"
        self._store(node, name, back[name])
        return back[name], why

    def _store(self, node: str, name: str, value) -> None:
        with self._lock:
            values = self._values.get(node)
            if values is None:  # not read yet: its fetch will read this too
                return
            old = values.get(name)
            values[name] = value
            self._unreadable.get(node, set()).discard(name)
        if old != value:
            self._changed([(qualify(node, name), value)])

    def _changed(self, changed: list) -> None:
        if changed and self.on_change is not None:
            self.on_change(changed)

    def _on_event(self, event) -> None:
        from rcl_interfaces.msg import ParameterType as T

        node = event.node
        for p in list(event.new_parameters) + list(event.changed_parameters):
            if p.value.type != T.PARAMETER_NOT_SET:
                self._store(node, p.name, p.value)
        with self._lock:
            for p in event.deleted_parameters:
                self._values.get(node, {}).pop(p.name, None)
