"""What a web page or a greedy client can do to the Foxglove bridge: the proxy's Origin
allow-list and limits (against the real sdk server, no ROS), and the parameter writes bounded
to the graph's nodes and the schema, or refused with ``--read-only``.

Every check judges an outcome (a status, a close code, a count), never a duration.
"""

import asyncio
import json
import threading
import time

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from dualarm_ros.foxglove.access import DEFAULT_ORIGINS, MAX_CLIENT_MESSAGE, MAX_CONNECTIONS, OriginPolicy  # noqa: E402

SUBPROTOCOL = "foxglove.websocket.v1"


@pytest.fixture
def front():
    """The sdk's server on a loopback port and the proxy in front, allowing one extra origin:
    ``(url, proxy)``."""
    import foxglove

    from dualarm_ros.foxglove.proxy import SubprotocolProxy

    server = foxglove.start_server(name="access-test", host="127.0.0.1", port=0)
    proxy = SubprotocolProxy("127.0.0.1", 0, server.port, origins=OriginPolicy(["http://localhost:8080"]))
    port = proxy.start()
    try:
        yield f"ws://127.0.0.1:{port}", proxy
    finally:
        proxy.stop()
        server.stop()


async def _open(url, origin=None):
    return await websockets.connect(url, subprotocols=[SUBPROTOCOL], origin=origin, open_timeout=60,
                                    ping_interval=None, max_size=None)


async def _server_info(ws) -> dict:
    while True:
        msg = json.loads(await asyncio.wait_for(ws.recv(), 60))
        if msg["op"] == "serverInfo":
            return msg


def _status_of(url, origin) -> int:
    """101 if a connection with ``origin`` opens (and gets the sdk's serverInfo), else the HTTP status."""
    async def go():
        try:
            ws = await _open(url, origin)
        except websockets.exceptions.InvalidStatus as err:
            return err.response.status_code
        try:
            await _server_info(ws)
            return 101
        finally:
            await ws.close()
    return asyncio.run(go())


@pytest.mark.parametrize("origin, status", [
    (None, 101), *[(o, 101) for o in DEFAULT_ORIGINS], ("http://localhost:8080", 101),
    ("https://evil.example", 403), ("http://localhost:3000", 403), ("http://127.0.0.1:8765", 403),
    ("null", 403), ("https://app.foxglove.dev.evil.example", 403),
])
def test_the_origin_decides_at_the_handshake(front, capfd, origin, status):
    url, proxy = front
    assert _status_of(url, origin) == status
    err = capfd.readouterr().err
    if status == 403:
        assert proxy.refused[403] == 1 and proxy.connections == 0
        line = [ln for ln in err.splitlines() if "refused a connection" in ln]
        assert len(line) == 1 and repr(origin) in line[0] and "--foxglove-allow-origin" in line[0], err
    else:
        assert proxy.refused[403] == 0 and proxy.connections == 1


def test_two_origin_headers_are_refused(front):
    import socket

    url, proxy = front
    host, port = url.removeprefix("ws://").split(":")
    with socket.create_connection((host, int(port)), timeout=60) as s:
        s.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                  b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\nOrigin: https://app.foxglove.dev\r\n"
                  b"Origin: https://evil.example\r\n\r\n")
        answer = s.recv(4096)
    assert answer.startswith(b"HTTP/1.1 403 Forbidden\r\n") and proxy.connections == 0


def test_a_connection_over_the_limit_gets_503_and_one_closed_makes_room(front):
    url, proxy = front

    async def go():
        open_ = [await _open(url) for _ in range(MAX_CONNECTIONS)]
        for ws in open_:
            await _server_info(ws)
        try:
            await _open(url)
            over = 101
        except websockets.exceptions.InvalidStatus as err:
            over = err.response.status_code
        await open_.pop().close()
        end = time.monotonic() + 60  # the proxy notices the close in its own time
        while True:
            try:
                again = await _open(url)
                break
            except websockets.exceptions.InvalidStatus:
                assert time.monotonic() < end, "no room after a connection closed"
                await asyncio.sleep(0.2)
        await _server_info(again)
        for ws in open_ + [again]:
            await ws.close()
        return over

    assert asyncio.run(go()) == 503
    assert proxy.refused[503] >= 1 and proxy.connections >= MAX_CONNECTIONS + 1


@pytest.mark.parametrize("fragments", [1, 3])
def test_a_message_over_the_limit_closes_with_1009(front, fragments):
    url, _proxy = front

    async def go():
        ws = await _open(url)
        await _server_info(ws)
        size = MAX_CLIENT_MESSAGE + 1
        part = -(-size // fragments)
        big = "x" * size
        try:
            if fragments == 1:
                await ws.send(big)
            else:
                await ws.send(big[i:i + part] for i in range(0, size, part))
            while True:
                await asyncio.wait_for(ws.recv(), 60)
        except websockets.exceptions.ConnectionClosed:
            pass
        return ws.close_code, ws.close_reason

    code, reason = asyncio.run(go())
    assert code == 1009 and f"at most {MAX_CLIENT_MESSAGE}" in reason


def test_a_message_within_the_limit_is_passed_on(front):
    url, _proxy = front

    async def go():
        ws = await _open(url)
        await _server_info(ws)
        # a subscribe to a channel that does not exist, padded to the limit: the sdk answers it
        msg = json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99}], "pad": ""})
        await ws.send(msg[:-2] + "x" * (MAX_CLIENT_MESSAGE - len(msg)) + '"}')
        status = json.loads(await asyncio.wait_for(ws.recv(), 60))
        await ws.close()
        return status

    status = asyncio.run(go())
    assert status["op"] == "status" and "99" in status["message"], status


def test_subscriptions_past_the_limit_are_refused_with_an_error_status(monkeypatch):
    """Counted by the proxy: the subscribe that would pass the limit never reaches the sdk."""
    from dualarm_ros.foxglove import access, proxy

    monkeypatch.setattr(access, "MAX_SUBSCRIPTIONS", 3)
    conn = proxy.Connection(asyncio.new_event_loop(), 1)
    assert conn.subscriptions.limit == 3
    sent = []
    conn.send_text = sent.append
    sub = lambda *ids: json.dumps({"op": "subscribe", "subscriptions": [  # noqa: E731
        {"id": i, "channelId": i} for i in ids]}).encode()
    frame = lambda payload: bytes((0x81, 0x80 | len(payload))) + b"\0\0\0\0" + payload  # noqa: E731

    class Up:
        def __init__(self):
            self.data = b""

        def write(self, data):
            self.data += data

        async def drain(self):
            pass

        def close(self):
            pass

    async def relay(*payloads):
        reader = asyncio.StreamReader()
        for p in payloads:
            reader.feed_data(frame(p))
        reader.feed_eof()
        up = Up()
        await conn.relay_from_client(reader, up, None)
        return up.data

    forwarded = asyncio.run(relay(sub(1, 2), sub(3, 4), sub(3),
                                  json.dumps({"op": "unsubscribe", "subscriptionIds": [1]}).encode(), sub(4)))
    assert forwarded == frame(sub(1, 2)) + frame(sub(3)) + frame(
        json.dumps({"op": "unsubscribe", "subscriptionIds": [1]}).encode()) + frame(sub(4))
    assert len(sent) == 1 and json.loads(sent[0])["level"] == 2
    assert "holds 2 subscriptions and asked for 2 more (at most 3 per client)" in json.loads(sent[0])["message"]
    assert conn.subscriptions.ids == {2, 3, 4}


# ------------------------------------------------------------------ parameter writes
def _graph(calls: list):
    """A GraphParameters with no ROS node: its service calls are recorded, never made."""
    from rcl_interfaces.msg import ParameterValue

    from dualarm_ros.foxglove.graph_parameters import GraphParameters

    g = object.__new__(GraphParameters)
    g.node = None  # creating a client would fail
    g.graph_nodes = frozenset({"/plant", "/controller", "/reference", "/viz"})
    g._lock, g._stopping, g._waits, g._clients = threading.Lock(), threading.Event(), set(), {}
    g._values = {"/controller": {"controller.K_I": ParameterValue(type=3, double_value=5.0),
                                 "use_sim_time": ParameterValue(type=1, bool_value=False)}}
    g._writable, g._unreadable = {}, {}
    g.on_change = None
    g._call = lambda node, service, request, timeout=0: calls.append((node, service))
    return g


@pytest.mark.parametrize("node, name, why", [
    ("/evil", "controller.K_I", "node /evil is not one of the graph's nodes (allowed: /controller, /plant, "
                                "/reference, /viz)"),
    ("/controller", "use_sim_time", "use_sim_time is not a parameter of the schema"),
    ("/controller", "controller.no_such_gain", "controller.no_such_gain is not a parameter of the schema"),
])
def test_a_set_outside_the_graph_or_the_schema_is_refused_without_a_call(node, name, why):
    calls = []
    _back, reason = _graph(calls).set(node, name, 1.0)
    assert reason is not None and reason.startswith(why), reason
    assert calls == []


def test_a_node_outside_the_graph_gets_no_service_client():
    from rcl_interfaces.srv import GetParameters

    from dualarm_ros.foxglove.graph_parameters import GraphParameters

    g = _graph([])
    del g._call  # the real one
    for i in range(100):
        assert GraphParameters._call(g, f"/stranger{i}", "get_parameters", GetParameters.Request(names=["x"])) is None
    assert g._clients == {}
    assert g.fetch([f"/stranger{i}" for i in range(100)], 1.0) == []


def test_read_only_refuses_every_set_and_answers_the_values_as_they_are():
    from rcl_interfaces.msg import ParameterValue

    from dualarm_ros.foxglove.parameters import ParameterService

    class Graph:
        on_change, sets = None, []

        def values(self, nodes):
            return [("/controller.controller.K_I", ParameterValue(type=3, double_value=5.0))]

        def set(self, *args):
            self.sets.append(args)
            return None, None

    class Conn:
        def __init__(self):
            self.sent, self.cond = [], threading.Condition()

        def send_text(self, text):
            with self.cond:
                self.sent.append(json.loads(text))
                self.cond.notify_all()

    graph, conn = Graph(), Conn()
    service = ParameterService(graph, read_only=True)
    service.opened(conn)
    try:
        assert service.offer(conn, json.dumps({"op": "setParameters", "id": "s", "parameters": [
            {"name": "/controller.controller.K_I", "value": 0.5}]}).encode())
        with conn.cond:
            assert conn.cond.wait_for(lambda: any(m["op"] == "parameterValues" for m in conn.sent), 60)
    finally:
        service.stop()
    status = [m for m in conn.sent if m["op"] == "status"]
    assert len(status) == 1 and status[0]["level"] == 2
    assert status[0]["message"] == ("/controller.controller.K_I = 0.5 refused: the bridge is read-only "
                                    "(--foxglove-read-only)")
    assert [m for m in conn.sent if m["op"] == "parameterValues"][0]["parameters"] == [
        {"name": "/controller.controller.K_I", "value": 5.0, "type": "float64"}]
    assert graph.sets == []


def test_the_options_are_on_both_commands_and_a_bad_origin_is_one_line(ros_env, tmp_path):
    import subprocess
    import sys

    from dualarm_ros import run_all
    from dualarm_ros.foxglove import bridge

    args = bridge._parse(["--allow-origin", "http://localhost:8080", "--foxglove-allow-origin", "https://x.example",
                          "--read-only"])
    assert args.read_only and {"http://localhost:8080", "https://x.example"} <= args.origins.allowed
    ns = run_all.build_parser().parse_args(["--foxglove", "--foxglove-allow-origin", "http://a:1",
                                            "--foxglove-read-only"])
    assert ns.foxglove_allow_origin == ["http://a:1"] and ns.foxglove_read_only
    out = subprocess.run([sys.executable, "-m", "dualarm_ros.run_all", "--foxglove", "0", "--foxglove-allow-origin",
                          "https://x.example/app", "--output", str(tmp_path)], env=ros_env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "--foxglove-allow-origin 'https://x.example/app': allowed an origin, scheme://host[:port], no path" \
        in out.stderr
