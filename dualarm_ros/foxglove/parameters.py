"""The Parameters capability: Foxglove's parameter panel on the graph nodes' ROS parameters.

A Foxglove parameter name is the node's fully qualified name, a dot, and the ROS
parameter's name, as foxglove_bridge names them::

    /controller.controller.K_I   ->  node /controller, parameter controller.K_I
    /plant.sim.dt                ->  node /plant, parameter sim.dt

A ROS node name holds no dot, so the first dot ends it. Gets and sets go to the nodes
through :class:`.graph_parameters.GraphParameters` (each node's own parameter services; a
set is validated by the node itself). A refusal's reason is sent to the client as an error
status (``/controller.controller.K_I = -1.0 refused by /controller: ...``), the value read
back unchanged. A whole number sent for a floating-point parameter is set as that float. With
``read_only`` (``--foxglove-read-only``) every set is refused with an error status and
answered with the values as they are.

Who answers, and on which thread. The proxy (:mod:`.proxy`) hands this module every
``getParameters``, ``setParameters``, ``subscribeParameterUpdates`` and
``unsubscribeParameterUpdates`` a client sends, and the sdk never sees them. The sdk's
server runs a listener's callback inline in the client's connection task, whose sending
half then waits too: a callback that made the service calls (16-60 s for every node's
parameters) stopped that client's messages, and Lichtblick asks for every parameter every
15 s. And the sdk's ``publish_parameter_values``, called from Python, can deadlock the
process against a client's ``subscribeParameterUpdates`` (it waits for the sdk's parameter
lock holding the GIL, while the sdk calls the listener holding that lock). Here a request
is parsed on the proxy's thread and queued (:class:`ParameterService`); the service calls
run on threads of their own (:mod:`.graph_parameters`); the answer, with the request's id,
goes into that client's stream between two of the sdk's messages.

An answer lists first the parameters a node lets change, then the rest, each part by node
and name; Lichtblick's parameter panel keeps the order it is sent.

A request for every parameter fetches every graph node at once and waits at most
:data:`REQUEST_TIMEOUT_S` for them, but not for a node that did not answer its last fetch;
a node that has not answered by then is answered with the values last read from it (kept
current by ``/parameter_events``), or left out if none were, and its fetch goes on. A
client has one request for every parameter under way and one waiting (answering every id
sent meanwhile), and at most :data:`MAX_PENDING` other requests unanswered: asking again
and again costs nothing more.
"""

from __future__ import annotations

import sys
import threading
from concurrent.futures import ThreadPoolExecutor

from .param_values import ParameterNameError, from_json, split_name, to_json
from .text_messages import client_request, send_parameter_values, send_status

#: How long a get waits for the nodes' fetches before answering with what it has (s).
REQUEST_TIMEOUT_S = 5.0
#: A client's requests unanswered at once, of each kind; one more is refused with an error status.
MAX_PENDING = 8
#: Threads answering requests.
REQUEST_THREADS = 4
#: The client requests this module answers (the proxy keeps them from the sdk).
OPS = ("getParameters", "setParameters", "subscribeParameterUpdates", "unsubscribeParameterUpdates")


class ParameterService:
    """The protocol's parameter requests, answered from a
    :class:`~.graph_parameters.GraphParameters`; the
    proxy's handler (:meth:`opened`, :meth:`offer`, :meth:`closed`).

    :meth:`offer` runs on the proxy's thread: it parses a request and queues it, nothing
    more. The answers go back through the connection's ``send_text`` (any thread).
    """

    def __init__(self, graph, read_only: bool = False):
        self.graph = graph
        self.read_only = read_only
        self._lock = threading.Lock()
        self._clients: dict[object, _Client] = {}
        self._pool = ThreadPoolExecutor(REQUEST_THREADS, thread_name_prefix="foxglove-requests")
        graph.on_change = self._push

    def stop(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

    # ---------------------------------------------------------------- the proxy's side
    def opened(self, conn) -> None:
        with self._lock:
            self._clients[conn] = _Client()

    def closed(self, conn) -> None:
        with self._lock:
            self._clients.pop(conn, None)

    def offer(self, conn, payload: bytes) -> bool:
        """Take ``payload`` (a client's text message) if it is a parameter request."""
        got = client_request(payload, b"arameter")
        if got is None:
            return False
        op, msg = got
        with self._lock:
            client = self._clients.get(conn)
        if op not in OPS or client is None:
            return False
        names = msg.get("parameterNames")
        request_id = msg.get("id")
        if op != "setParameters" and not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            send_status(conn, f"{op}: parameterNames = {str(names)[:80]} is not a list of names", 2)
        elif op == "subscribeParameterUpdates":
            with self._lock:
                client.subscribed |= set(names)
        elif op == "unsubscribeParameterUpdates":
            with self._lock:
                client.subscribed -= set(names)
        elif op == "getParameters" and not names:
            self._get_all(conn, client, request_id)
        elif op == "getParameters":
            if self._admit(conn, client, op):
                self._submit(client, self._answer_get, conn, names, request_id)
        else:
            params = msg.get("parameters")
            if not (isinstance(params, list) and all(isinstance(p, dict) and isinstance(p.get("name"), str)
                                                     for p in params)):
                send_status(conn, f"setParameters: parameters = {str(params)[:80]} is not a list of "
                              "{name, value} objects", 2)
            elif self._admit(conn, client, op):
                self._submit(client, self._answer_set, conn, params, request_id)
        return True

    def _admit(self, conn, client, op: str) -> bool:
        with self._lock:
            if client.pending < MAX_PENDING:
                client.pending += 1
                return True
            n = client.pending
        send_status(conn, f"{op} refused: {n} requests of this client are unanswered (at most {MAX_PENDING}); "
                      "ask again once one is answered", 2)
        return False

    def _submit(self, client, answer, *args) -> None:
        def run():
            try:
                answer(*args)
            finally:
                with self._lock:
                    client.pending -= 1
        try:
            self._pool.submit(run)
        except RuntimeError:  # stopping
            pass

    def _get_all(self, conn, client, request_id) -> None:
        # A client's every-parameter requests: one under way, and one waiting that answers
        # every id that came meanwhile (at most MAX_PENDING), started when the first is done.
        # A client asking every few seconds while the nodes are slow costs one fetch at a time.
        with self._lock:
            if client.get_all is not None:
                if len(client.get_all) < MAX_PENDING:
                    client.get_all.append(request_id)
                    return
                n = len(client.get_all)
            elif client.get_all_running:
                client.get_all = [request_id]
                return
            else:
                client.get_all_running, n = True, 0
        if n:
            send_status(conn, f"getParameters refused: {n} requests for every parameter of this client are "
                          f"waiting (at most {MAX_PENDING}); ask again once one is answered", 2)
            return
        try:
            self._pool.submit(self._answer_get_all, conn, client, [request_id])
        except RuntimeError:  # stopping
            pass

    # ---------------------------------------------------------------- the answers
    def _answer_get_all(self, conn, client, ids: list) -> None:
        try:
            nodes = self.graph.nodes()
            self.graph.fetch(nodes, REQUEST_TIMEOUT_S)
            self.graph.forget(nodes)
            params = [j for q, v in self.graph.values(nodes) if (j := to_json(q, v)) is not None]
            for request_id in ids:
                send_parameter_values(conn, params, request_id)
        finally:
            with self._lock:
                waiting, client.get_all = client.get_all, None
                client.get_all_running = waiting is not None
            if waiting is not None:
                try:
                    self._pool.submit(self._answer_get_all, conn, client, waiting)
                except RuntimeError:  # stopping
                    pass

    def _answer_get(self, conn, names: list[str], request_id) -> None:
        by_node: dict[str, set] = {}
        for q in names:
            try:
                node, _ = split_name(q)
            except ParameterNameError:
                continue
            by_node.setdefault(node, set()).add(q)
        self.graph.fetch(list(by_node), REQUEST_TIMEOUT_S)
        wanted = set(names)
        params = [j for q, v in self.graph.values(list(by_node)) if q in wanted and (j := to_json(q, v)) is not None]
        send_parameter_values(conn, params, request_id)

    def _answer_set(self, conn, params: list[dict], request_id) -> None:
        out = []
        for i, p in enumerate(params):
            try:
                node, name = split_name(p["name"])
            except ParameterNameError as err:
                _refused(conn, str(err), request_id, i)
                continue
            value = from_json(p)
            if self.read_only:
                back = dict(self.graph.values([node])).get(p["name"])
                why = "refused: the bridge is read-only (--foxglove-read-only)"
            else:
                back, why = self.graph.set(node, name, value)
            if why is not None:
                sep = " " if why.startswith("refused") else ": "
                _refused(conn, f"{p['name']} = {value!r}{sep}{why}", request_id, i)
            if back is not None and (j := to_json(p["name"], back)) is not None:
                out.append(j)
        send_parameter_values(conn, out, request_id)

    def _push(self, changed: list) -> None:
        """Changed values to every client subscribed to them (any thread)."""
        names = {q for q, _ in changed}
        with self._lock:
            targets = [(conn, c.subscribed & names) for conn, c in self._clients.items() if c.subscribed]
        for conn, wanted in targets:
            params = [j for q, v in changed if q in wanted and (j := to_json(q, v)) is not None]
            if params:
                send_parameter_values(conn, params, None)


class _Client:
    """One connection's parameter state."""

    __slots__ = ("subscribed", "pending", "get_all", "get_all_running")

    def __init__(self):
        self.subscribed: set[str] = set()
        self.pending = 0                   # named gets and sets admitted and not yet answered
        self.get_all: list | None = None   # ids of the every-parameter request waiting to start
        self.get_all_running = False


def _refused(conn, why: str, request_id, i: int) -> None:
    print(f"foxglove: {why}", file=sys.stderr, flush=True)
    send_status(conn, why, 2, f"parameter-refused-{request_id or ''}-{i}")
