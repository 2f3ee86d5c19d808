"""The Foxglove bridge, through the real commands: a running graph, the bridge, real clients.

Clients: the ``websockets`` package speaking the Foxglove WebSocket protocol with each
subprotocol name (``foxglove.sdk.v1``, ``foxglove.websocket.v1``), and the
``@foxglove/ws-protocol`` client from npm under Node (skipped, with the reason, where node,
npm or the registry is not available). Payloads are decoded with rosbags; the advertised
``ros2msg`` schemas are parsed by rosbags' own message parser.
"""

from __future__ import annotations

import asyncio
import doctest
import json
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time

import pytest

PY = sys.executable
PROJECT_TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState", "/arm1/wrench": "geometry_msgs/msg/WrenchStamped",
    "/arm2/wrench": "geometry_msgs/msg/WrenchStamped", "/object/state": "nav_msgs/msg/Odometry",
    "/joint_commands": "sensor_msgs/msg/JointState", "/controller/state": "sensor_msgs/msg/JointState", "/reference/trajectory": "trajectory_msgs/msg/JointTrajectory",
    "/reference/internal_force": "trajectory_msgs/msg/JointTrajectory",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray", "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
    "/viz/markers": "visualization_msgs/msg/MarkerArray",  # the scene: run_all starts the viz node
}
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
K_I = "/controller.controller.K_I"


# ------------------------------------------------------------------ without ROS
def test_doctests_of_the_proxy_and_the_parameter_names():
    from dualarm_ros.foxglove import bridge, frames, param_values, proxy, text_messages

    for mod in (proxy, frames, param_values, bridge, text_messages):
        res = doctest.testmod(mod)
        assert res.attempted > 0 and res.failed == 0, mod.__name__


def _frames(rng, server: bool):
    """A random stream of WebSocket frames: ``(bytes, boundaries, messages)``, where a message
    is ``(opcode, payload, its frames and the control frames among them, in order)``, each
    of those ``(is_control, bytes)``."""
    import random

    import numpy as np

    def frame(fin, opcode, payload):
        n = len(payload)
        head = bytes(((0x80 if fin else 0) | opcode,))
        mask = 0 if server else 0x80
        if n < 126:
            head += bytes((mask | n,))
        elif n < 65536:
            head += bytes((mask | 126,)) + struct.pack(">H", n)
        else:
            head += bytes((mask | 127,)) + struct.pack(">Q", n)
        if server:
            return head + payload
        key = bytes(rng.randrange(256) for _ in range(4))
        masked = np.frombuffer(payload, np.uint8) ^ np.resize(np.frombuffer(key, np.uint8), n)
        return head + key + masked.tobytes()

    assert isinstance(rng, random.Random)
    out, bounds, messages = bytearray(), [0], []
    for _ in range(40):
        opcode = rng.choice([1, 1, 2])
        size = rng.choice([0, 3, 120, 125, 126, 300, 2000] * 3 + [65535, 70000])
        payload = (b"keep " if rng.random() < 0.5 else b"pass ") * (size // 5) if opcode == 1 else \
            rng.randbytes(size)
        parts = sorted(rng.sample(range(1, len(payload)), min(rng.randrange(3), max(len(payload) - 1, 0))))
        pieces = [payload[a:b] for a, b in zip([0] + parts, parts + [len(payload)])]
        seq = []
        for i, piece in enumerate(pieces):
            seq.append((False, frame(i == len(pieces) - 1, opcode if i == 0 else 0, piece)))
            if i < len(pieces) - 1 and rng.random() < 0.5:  # a ping among the fragments
                seq.append((True, frame(True, 9, b"ping")))
        out += b"".join(f for _, f in seq)
        bounds.append(len(out))
        messages.append((opcode, payload, seq))
    return bytes(out), bounds, messages


def _chunks(rng, data: bytes):
    i = 0
    while i < len(data):
        n = rng.choice([1, 2, 7, 100, 4096, 65536] if rng.random() < 0.02 else [100, 4096, 65536])
        yield i, data[i:i + n]
        i += n


def test_frames_message_boundaries_and_held_texts_in_any_chunking():
    """The proxy's frame reading, over random streams cut at random: every boundary between
    two whole server messages is found (none inside a fragmented one), and of a client's
    stream exactly the taken text messages are missing, everything else in order."""
    import random

    from dualarm_ros.foxglove.frames import Boundaries, ClientMessages

    rng = random.Random(25)
    for _ in range(10):
        data, bounds, _ = _frames(rng, server=True)
        b = Boundaries()
        for start, chunk in _chunks(rng, data):
            end = start + len(chunk)
            inside = [p - start for p in bounds if start <= p <= end]
            assert b.feed(chunk) == (inside[0] if inside else None)
            assert b.at_boundary == (end in bounds)
        data, _, messages = _frames(rng, server=False)
        kept = []

        def keep(payload):
            if payload.startswith(b"keep"):
                kept.append(payload)
                return True
            return False

        cm = ClientMessages()
        got = b"".join(cm.feed(chunk, keep) for _, chunk in _chunks(rng, data))
        want = b""
        for opcode, payload, seq in messages:
            if opcode == 2:  # binary: as it came, pings among its fragments in place
                want += b"".join(f for _, f in seq)
            else:  # text: its pings first (sent on at once), then the message unless taken
                want += b"".join(f for c, f in seq if c)
                if not payload.startswith(b"keep"):
                    want += b"".join(f for c, f in seq if not c)
        assert got == want
        assert kept == [p for o, p, _ in messages if o == 1 and p.startswith(b"keep")]


class _Conn:
    """A connection stand-in: what the parameter service sent it."""

    def __init__(self):
        self.sent = []
        self.cond = threading.Condition()

    def send_text(self, text):
        with self.cond:
            self.sent.append(json.loads(text))
            self.cond.notify_all()

    def wait(self, pred, timeout=30.0):
        end = time.monotonic() + timeout
        with self.cond:
            while not pred(self.sent):
                assert self.cond.wait(max(end - time.monotonic(), 0.01)) or time.monotonic() < end, self.sent
            return list(self.sent)


class _SlowGraph:
    """A GraphParameters stand-in whose every fetch takes ``delay`` s (counted)."""

    def __init__(self, delay):
        self.delay, self.fetches, self.on_change = delay, 0, None

    def nodes(self):
        return ["/controller"]

    def fetch(self, nodes, timeout):
        self.fetches += 1
        time.sleep(self.delay)
        return []

    def forget(self, keep):
        pass

    def values(self, nodes):
        from rcl_interfaces.msg import ParameterValue

        return [("/controller.controller.K_I", ParameterValue(type=3, double_value=0.5))]


def test_parameter_requests_are_taken_at_once_coalesced_and_bounded():
    """The proxy's thread only queues: a request for every parameter is taken at once however
    slow the nodes are, and answered later with its id; requests that come while one is
    under way are all answered by one more fetch, not one each, and past MAX_PENDING of
    them, or of named requests, one is refused with an error status."""
    from dualarm_ros.foxglove.parameters import MAX_PENDING, ParameterService

    graph = _SlowGraph(delay=1.0)
    service = ParameterService(graph)
    conn = _Conn()
    service.opened(conn)
    answers = lambda s: [m for m in s if m["op"] == "parameterValues"]  # noqa: E731
    try:
        t = time.monotonic()
        for i in range(MAX_PENDING + 2):
            assert service.offer(conn, json.dumps({"op": "getParameters", "parameterNames": [],
                                                   "id": f"all{i}"}).encode())
        assert time.monotonic() - t < 0.5, "offer waited for the nodes"
        sent = conn.wait(lambda s: len(answers(s)) == MAX_PENDING + 1)
        assert sorted(m["id"] for m in answers(sent)) == sorted(f"all{i}" for i in range(MAX_PENDING + 1))
        assert all(m["parameters"] == [{"name": "/controller.controller.K_I", "value": 0.5, "type": "float64"}]
                   for m in answers(sent))
        refused = [m for m in sent if m["op"] == "status"]
        assert len(refused) == 1 and refused[0]["level"] == 2 and f"at most {MAX_PENDING}" in refused[0]["message"]
        assert graph.fetches == 2, "the one under way, then one for all who asked meanwhile"
        conn.sent.clear()
        for i in range(MAX_PENDING + 3):
            service.offer(conn, json.dumps({"op": "getParameters", "parameterNames": ["/controller.x"],
                                            "id": f"g{i}"}).encode())
        sent = conn.wait(lambda s: len(answers(s)) == MAX_PENDING)
        refused = [m for m in sent if m["op"] == "status"]
        assert len(refused) == 3 and all(m["level"] == 2 and f"at most {MAX_PENDING}" in m["message"]
                                         for m in refused)
        assert not service.offer(conn, b'{"op": "subscribe", "subscriptions": []}'), "not a parameter request"
        assert service.offer(conn, b'{"op": "getParameters", "parameterNames": 3}')
        bad = conn.wait(lambda s: s[-1]["op"] == "status")[-1]["message"]
        assert bad == "getParameters: parameterNames = 3 is not a list of names"
    finally:
        service.stop()


def test_shipped_layout_is_the_generated_one_and_labels_match_the_indices():
    from dualarm_sim.params.scenario import load_scenario

    from dualarm_ros.foxglove.layout import layout, shipped_path, text
    from dualarm_sim.names import controller_state_names

    paper = load_scenario("paper")
    assert shipped_path().read_text() == text(paper), "config/foxglove/dualarm.json is stale: regenerate it"
    names = controller_state_names(2)
    cfg = layout(paper)["configById"]
    assert cfg["3D!scene"]["followTf"] == "world" and "/viz/markers" in cfg["3D!scene"]["topics"]
    assert cfg["DiagnosticSummary!diagnostics"]["topicToRender"] == "/diagnostics"
    labels = []
    for key in ("Plot!tracking", "Plot!internal_force", "Plot!torques"):
        for s in cfg[key]["paths"]:
            i = int(re.fullmatch(r"/controller/state\.position\[(\d+)\]", s["value"]).group(1))
            assert s["label"].split(" ")[0] == names[i]
            labels.append(names[i])
    assert labels[:2] == ["e_x", "e_y"] and "e_FI_arm2_fy" in labels and "tau_arm2_joint2" in labels
    three = layout(load_scenario("three_arms"))["configById"]
    assert [s["label"].split(" ")[0] for s in three["Plot!torques"]["paths"]][-1] == "tau_arm3_joint2"


@pytest.mark.parametrize("name", ["paper", "three_arms", "circle", "robust", "waypoints_squeeze_step"])
def test_the_3d_view_holds_the_whole_cell_of_each_scenario(name):
    """Every base, elbow, end effector, object corner and F_Id arrow of the cell, with the
    object anywhere on its path (random instants of the run), lies inside the layout's
    orthographic view (centre, height ``distance``, width ``distance * PANEL_ASPECT``)."""
    import random

    import numpy as np

    from dualarm_sim.model.chain import MultiArmSystem
    from dualarm_sim.params.scenario import load_scenario
    from dualarm_sim.reference.trajectory import Reference
    from dualarm_sim.drawing.scene import arrow, object_box, scene_at

    from dualarm_ros.foxglove.layout import PANEL_ASPECT, layout

    sc = load_scenario(name)
    cam = layout(sc)["configById"]["3D!scene"]["cameraState"]
    assert cam["perspective"] is False and cam["phi"] == 0 and cam["thetaOffset"] == 0, "from above, x right"
    half = np.array([cam["distance"] * PANEL_ASPECT, cam["distance"]]) / 2
    centre = np.array(cam["targetOffset"][:2])
    model, ref = MultiArmSystem.from_scenario(sc), Reference(sc.reference)
    w, h = object_box(sc)
    rng = random.Random(7)
    for t in [0.0] + [rng.uniform(0, sc.sim.duration) for _ in range(50)]:
        x, y = ref.position(t) if t else tuple(sc.initial.x)
        s = scene_at(model, [arm.ik(x + arm.rx, y + arm.ry) for arm in model.arms], F_Id=list(ref.internal_force(t)))
        pts = [s.bases, s.elbows, s.tips, s.object_xy + [[-w / 2, -h / 2], [w / 2, h / 2]]]
        pts += [np.array([arrow(g, f)[1] for g, f in zip(s.grasps, s.F_Id)])]
        p = np.vstack(pts)
        assert (np.abs(p - centre) <= half).all(), f"{name} at t = {t:.2f} s: {p[np.abs(p - centre) > half]}"
    assert cam["distance"] < 8.0, "and not a view so wide that the cell is a speck"


def test_bad_port_is_one_line():
    r = subprocess.run([PY, "-m", "dualarm_ros.foxglove", "--port", "70000"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "--port = 70000 is out of range: 0 to 65535" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.ros
def test_a_port_in_use_is_one_line(ros_env):
    import socket

    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        r = subprocess.run([PY, "-m", "dualarm_ros.foxglove", "--port", str(port)], capture_output=True, text=True,
                           timeout=120, env=ros_env)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"foxglove: cannot listen on 127.0.0.1:{port}: Address already in use" in r.stderr
    assert "Traceback" not in r.stderr


# ------------------------------------------------------------------ the live graph
def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    return env


class Lines:
    """A child's stdout, read by a thread, so a test can wait for a line."""

    def __init__(self, proc):
        self.proc, self.lines, self.cond = proc, [], threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            with self.cond:
                self.lines.append(line)
                self.cond.notify_all()

    def wait_for(self, pattern: str, timeout: float = 120.0, after: int = 0):
        end = time.monotonic() + timeout
        with self.cond:
            while True:
                for line in self.lines[after:]:
                    m = re.search(pattern, line)
                    if m:
                        return m
                left = end - time.monotonic()
                assert left > 0 and self.proc.poll() is None, f"no line matching {pattern!r}: {self.lines[-5:]}"
                self.cond.wait(min(left, 1.0))


def _start(cmd, env):
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    return p, Lines(p)


def _stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture(scope="module")
def live(ros_domain_module):
    """A wall-clock graph and a bridge on a free port: ``ws://127.0.0.1:<port>``."""
    env = _env(ros_domain_module)
    graph, graph_out = _start([PY, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", "240"], env)
    bridge, bridge_out = _start([PY, "-m", "dualarm_ros.foxglove", "--port", "0"], env)
    try:
        port = int(bridge_out.wait_for(r"serving ws://localhost:(\d+)").group(1))
        graph_out.wait_for(r"^t = ")  # the loop runs
        yield f"ws://127.0.0.1:{port}", graph, bridge_out, ros_domain_module
    finally:
        _stop(bridge, graph)


async def _connect(url, subprotocol):
    import websockets

    # No keepalive pings: on a loaded machine a pong more than 20 s late (websockets' default)
    # would close a connection the test is still reading; each read has its own timeout.
    return await websockets.connect(url, subprotocols=[subprotocol], max_size=None, open_timeout=30,
                                    ping_interval=None)


async def _advertised(ws, topics, timeout=60.0) -> dict:
    """``{topic: channel}`` once every one of ``topics`` is advertised."""
    chans = {}
    end = time.monotonic() + timeout
    while not set(topics) <= set(chans):
        msg = await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.1))
        if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
            chans.update({c["topic"]: c for c in json.loads(msg)["channels"]})
    return chans


async def _collect(ws, sub_ids: set, n: int, timeout=60.0) -> dict:
    got = {i: [] for i in sub_ids}
    end = time.monotonic() + timeout
    while min(len(v) for v in got.values()) < n:
        msg = await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.1))
        if isinstance(msg, bytes) and msg[0] == 1:  # messageData: op, subscription id, log time, payload
            sid = struct.unpack_from("<I", msg, 1)[0]
            if sid in got:
                got[sid].append(msg[13:])
    return got


def _schema_types(text: str, type_name: str) -> dict:
    """rosbags' own parser over a ros2msg schema text (the type and every dependency)."""
    from rosbags.typesys import get_types_from_msg

    types = {}
    for i, part in enumerate(text.split("=" * 80 + "\n")):
        name = type_name
        if i:
            head, part = part.split("\n", 1)
            name = head.removeprefix("MSG: ").strip()
        types.update(get_types_from_msg(part, name))
    return types


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("subprotocol", SUBPROTOCOLS)
def test_the_bridge_listens_on_loopback_only_and_offers_parameters_alone(live, subprotocol):
    """By default both of the bridge's sockets (the public proxy and the sdk's server behind it)
    are on 127.0.0.1; on the wall clock the server offers the parameters capability only (get, set,
    subscribe): no
    client publishing, services, assets or connection graph."""
    import psutil

    url = live[0]
    port = int(url.rsplit(":", 1)[1])
    owner = {c.pid for c in psutil.net_connections(kind="tcp")
             if c.status == psutil.CONN_LISTEN and c.laddr.port == port}
    assert len(owner) == 1, owner
    listening = [c.laddr for c in psutil.Process(owner.pop()).net_connections(kind="tcp")
                 if c.status == psutil.CONN_LISTEN]
    assert len(listening) == 2 and {a.ip for a in listening} == {"127.0.0.1"}, listening

    async def go():
        ws = await _connect(url, subprotocol)
        try:
            while True:
                msg = await asyncio.wait_for(ws.recv(), 60)
                if isinstance(msg, str) and json.loads(msg)["op"] == "serverInfo":
                    return json.loads(msg)
        finally:
            await ws.close()

    info = asyncio.run(go())
    assert info["capabilities"] == ["parameters", "parametersSubscribe"], info  # what Capability.Parameters offers
    assert info["supportedEncodings"] == ["cdr"], info


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("subprotocol", SUBPROTOCOLS)
def test_client_is_advertised_every_topic_and_decodes_joint_states(live, subprotocol):
    from rosbags.typesys import Stores, get_typestore

    from dualarm_ros.bag import message_definition

    url = live[0]
    store = get_typestore(Stores.ROS2_JAZZY)

    async def go():
        ws = await _connect(url, subprotocol)
        try:
            assert ws.subprotocol == subprotocol
            chans = await _advertised(ws, PROJECT_TOPICS)
            for topic, type_name in PROJECT_TOPICS.items():
                c = chans[topic]
                assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("cdr", "ros2msg", type_name)
                assert c["schema"] == message_definition(type_name)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 1, "channelId": chans["/joint_states"]["id"]},
                {"id": 2, "channelId": chans["/controller/state"]["id"]}]}))
            got = await _collect(ws, {1, 2}, 300)
            return chans, got
        finally:
            await ws.close()

    chans, got = asyncio.run(go())
    # The schema is enough to decode: a typestore built from it alone (no ROS installation).
    own = get_typestore(Stores.EMPTY)
    own.register(_schema_types(chans["/joint_states"]["schema"], "sensor_msgs/msg/JointState"))
    states = [store.deserialize_cdr(b, "sensor_msgs/msg/JointState") for b in got[1]]
    assert [own.deserialize_cdr(got[1][0], "sensor_msgs/msg/JointState").position.tolist()] == \
           [states[0].position.tolist()]
    assert list(states[0].name) == ["arm1_joint1", "arm1_joint2", "arm2_joint1", "arm2_joint2"]
    assert all(len(s.position) == 4 for s in states)
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states]
    steps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
    assert steps[len(steps) // 2] == 1_000_000, "the 1 kHz stream, one state per 1 ms of plant time"
    ctl = store.deserialize_cdr(got[2][0], "sensor_msgs/msg/JointState")
    assert list(ctl.name)[:2] == ["e_x", "e_y"]


ROS_SET = """
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
rclpy.init()
node = Node("setter")
client = AsyncParameterClient(node, "/controller")
client.wait_for_services(60)
future = client.set_parameters([Parameter("controller.K_I", value=8.5)])
rclpy.spin_until_future_complete(node, future, timeout_sec=60)
print(future.result().results[0].successful)
"""


async def _request(ws, op: dict, want: str, timeout=60.0) -> list[dict]:
    """Send ``op``; the text messages received until one with op ``want`` and this id."""
    await ws.send(json.dumps(op))
    seen = []
    end = time.monotonic() + timeout
    while True:
        msg = await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.1))
        if isinstance(msg, str):
            seen.append(json.loads(msg))
            if seen[-1]["op"] == want and seen[-1].get("id") == op["id"]:
                return seen


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
def test_parameters_list_set_read_back_and_refusal(live):
    url = live[0]
    env = _env(live[3])

    async def go():
        ws = await _connect(url, "foxglove.websocket.v1")
        try:
            # Asked again until the graph's nodes are seen: the bridge answers with the nodes it
            # has discovered, and a request right after start can come before some of them.
            end = time.monotonic() + 60
            while True:
                listed = (await _request(ws, {"op": "getParameters", "parameterNames": [], "id": "all"},
                                         "parameterValues"))[-1]["parameters"]
                names = {p["name"] for p in listed}
                if {K_I, "/plant.sim.dt", "/reference.scenario"} <= names or time.monotonic() > end:
                    break
                await asyncio.sleep(1.0)
            assert {K_I, "/plant.sim.dt", "/reference.scenario"} <= names
            assert not any(n.startswith("/foxglove_bridge") for n in names)
            before = (await _request(ws, {"op": "getParameters", "parameterNames": [K_I], "id": "g1"},
                                     "parameterValues"))[-1]["parameters"]
            # A whole number for a float parameter is that float.
            setp = (await _request(ws, {"op": "setParameters", "parameters": [{"name": K_I, "value": 7}],
                                        "id": "s1"}, "parameterValues"))[-1]["parameters"]
            again = (await _request(ws, {"op": "getParameters", "parameterNames": [K_I], "id": "g2"},
                                    "parameterValues"))[-1]["parameters"]
            refused = await _request(ws, {"op": "setParameters", "parameters": [{"name": K_I, "value": -1.0}],
                                          "id": "s2"}, "parameterValues")
            after = (await _request(ws, {"op": "getParameters", "parameterNames": [K_I], "id": "g3"},
                                    "parameterValues"))[-1]["parameters"]
            # Subscribed, a change made elsewhere (a ROS client of the node's service) arrives.
            await ws.send(json.dumps({"op": "subscribeParameterUpdates", "parameterNames": [K_I]}))
            setter = await asyncio.to_thread(subprocess.run, [PY, "-c", ROS_SET], env=env, capture_output=True,
                                             text=True, timeout=120)
            assert setter.stdout.strip() == "True", setter.stdout + setter.stderr
            seen = []
            end = time.monotonic() + 60
            while not any(m["op"] == "parameterValues" and "id" not in m for m in seen):
                msg = await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.1))
                if isinstance(msg, str):
                    seen.append(json.loads(msg))
            update = [m for m in seen if m["op"] == "parameterValues" and "id" not in m][0]["parameters"]
            return before, setp, again, refused, after, update
        finally:
            await ws.close()

    before, setp, again, refused, after, update = asyncio.run(go())
    assert before[0]["value"] != 7.0
    assert setp == again == [{"name": K_I, "type": "float64", "value": 7.0}]
    status = [m for m in refused if m["op"] == "status"]
    assert status and status[0]["level"] == 2, refused
    assert f"{K_I} = -1.0 refused by /controller:" in status[0]["message"]
    assert "K_I" in status[0]["message"].split("refused by /controller:")[1], "the node's reason"
    assert refused[-1]["parameters"] == after == again, "a refused value leaves the parameter as it was"
    assert update == [{"name": K_I, "type": "float64", "value": 8.5}]


JS_CLIENT = r"""
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const client = new FoxgloveClient({ ws: new WebSocket(process.argv[2], [FoxgloveClient.SUPPORTED_SUBPROTOCOL]) });
const out = { protocol: FoxgloveClient.SUPPORTED_SUBPROTOCOL, topics: [], messages: 0 };
const done = () => { console.log(JSON.stringify(out)); process.exit(0); };
client.on("error", (e) => { console.error(String(e)); process.exit(1); });
client.on("serverInfo", (info) => { out.server = info.name; });
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.topics.push(ch.topic);
    if (ch.topic === "/joint_states") client.subscribe(ch.id);
  }
});
client.on("message", ({ data }) => { out.messages += 1; out.bytes = data.byteLength; if (out.messages >= 100) done(); });
setTimeout(() => { console.error("timeout: " + JSON.stringify(out)); process.exit(1); }, 90000);
"""


@pytest.fixture(scope="module")
def ws_protocol_dir(tmp_path_factory):
    """``@foxglove/ws-protocol`` and ``ws`` from npm in a temporary directory (or a skip with the reason)."""
    if not (shutil.which("node") and shutil.which("npm")):
        pytest.skip("node or npm not on PATH: the @foxglove/ws-protocol client cannot run")
    d = tmp_path_factory.mktemp("ws_protocol")
    try:
        r = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent", "@foxglove/ws-protocol", "ws"],
                           cwd=d, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        pytest.skip("npm install @foxglove/ws-protocol did not finish within 300 s (no registry?)")
    if r.returncode != 0:
        pytest.skip(f"npm install @foxglove/ws-protocol failed (no registry?): {r.stderr.strip()[-300:]}")
    (d / "client.js").write_text(JS_CLIENT)
    return d


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
def test_the_foxglove_ws_protocol_client_under_node_connects_and_receives(live, ws_protocol_dir):
    url = live[0]
    r = subprocess.run(["node", "client.js", url], cwd=ws_protocol_dir, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["protocol"] == "foxglove.websocket.v1" and out["server"] == "dualarm"
    assert set(PROJECT_TOPICS) <= set(out["topics"]) and out["messages"] >= 100 and out["bytes"] > 40


# ------------------------------------------------ what Lichtblick and the Foxglove app send
# On connecting, and every 15 s after, the app asks for every parameter; it subscribes to the
# panels' topics and to the updates of every parameter it was sent. Here every 5 s, in
# windows of 5 s: each window must have messages of every topic (whatever their rate on a
# loaded machine), every request its answer, and a gain set from the client must be on the node.
APP_TOPICS = ["/viz/markers", "/controller/state", "/joint_states"]
APP_WINDOWS, APP_WINDOW_S, APP_EVERY_S = 4, 5.0, 5.0


def _param_get(env, node: str, name: str) -> str:
    r = subprocess.run([PY, "-m", "dualarm_ros.param", "get", node, name], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout.strip()


def _check_app_run(out: dict, gain: float, env) -> None:
    assert out["protocol"] == "foxglove.sdk.v1", "both names offered: the server's own"
    assert {"parameters", "parametersSubscribe"} <= set(out["capabilities"])
    assert len(out["windows"]) == APP_WINDOWS
    for i, w in enumerate(out["windows"]):
        assert all(w[t] > 0 for t in APP_TOPICS), f"window {i + 1} of {APP_WINDOW_S:g} s: {w} ({out['windows']})"
    g = out["get_all"]
    assert g["sent"] >= APP_WINDOWS and g["answered"] == g["sent"], g
    values = out["values"]
    # The controller's gains at least: a node that has not answered yet on a loaded machine
    # (each call may take 20 s) is answered later, not waited for.
    assert isinstance(values.get(K_I), float), sorted({n.split(".")[0] for n in values})
    assert not any(n.startswith("/foxglove_bridge") for n in values)
    assert list(values).index(K_I) < 20, "what a node lets change comes first (the panel keeps the order)"
    assert out["subscribed_updates"] >= len(values), "subscribed to the updates of what it was sent"
    assert out["set"][K_I]["answer"] == gain, out["set"]
    assert out["updates"].get(K_I) == gain, "the change, to a client subscribed to it"
    assert _param_get(env, "/controller", "controller.K_I") == f"Double value is: {gain}"


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
def test_the_apps_requests_leave_every_subscription_fed_and_are_answered(live):
    url, env = live[0], _env(live[3])
    r = subprocess.run([PY, "-m", "benchmarks.foxglove_app", "--url", url, "--json", "--topics", *APP_TOPICS,
                        "--windows", str(APP_WINDOWS), "--window", str(APP_WINDOW_S), "--every", str(APP_EVERY_S),
                        "--set", f"{K_I}=6.5"], env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    _check_app_run(json.loads(r.stdout), 6.5, env)


JS_APP = r"""
// What Lichtblick's FoxgloveWebSocketPlayer sends, through the @foxglove/ws-protocol client.
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const [url, topicsArg, windowsArg, windowArg, everyArg, setName, setValue] = process.argv.slice(2);
const topics = topicsArg.split(","), windows = +windowsArg, windowMs = 1000 * +windowArg, everyMs = 1000 * +everyArg;
const ws = new WebSocket(url, ["foxglove.websocket.v1", "foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const out = { windows: [], get_all: { sent: 0, answered: 0, sizes: [] }, values: {}, updates: {}, set: {},
              subscribed_updates: 0, statuses: [] };
const subs = new Map(), seen = new Set();
let caps = [], t0 = null, timer = null, setSent = false;
const counts = Array.from({ length: windows }, () => ({}));
const getAll = () => { out.get_all.sent += 1; client.getParameters([], "get-all-params"); };
const finish = () => {
  out.windows = counts.map((c) => Object.fromEntries(topics.map((t) => [t, c[t] ?? 0])));
  console.log(JSON.stringify(out));
  process.exit(0);
};
const maybeFinish = () => {
  if (t0 === null || Date.now() < t0 + windows * windowMs) return;
  clearInterval(timer);
  const owed = out.get_all.sent - out.get_all.answered + (setSent && out.set[setName].answer === null ? 1 : 0);
  if (owed === 0 || Date.now() > t0 + windows * windowMs + 30000) finish();
};
setInterval(maybeFinish, 200);
client.on("error", (e) => { console.error(String(e)); process.exit(1); });
client.on("open", () => { out.protocol = ws.protocol; });
client.on("serverInfo", (info) => {
  caps = info.capabilities; out.capabilities = caps;
  if (caps.includes("parameters")) { getAll(); timer = setInterval(getAll, everyMs); }
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    if (topics.includes(ch.topic) && ![...subs.values()].includes(ch.topic)) {
      subs.set(client.subscribe(ch.id), ch.topic);
    }
  }
  if (t0 === null && topics.every((t) => [...subs.values()].includes(t))) t0 = Date.now();
});
client.on("message", ({ subscriptionId }) => {
  if (t0 === null) return;
  const w = Math.floor((Date.now() - t0) / windowMs);
  if (w < windows) { const t = subs.get(subscriptionId); counts[w][t] = (counts[w][t] ?? 0) + 1; }
});
client.on("parameterValues", ({ parameters, id }) => {
  if (id === "get-all-params") {
    out.get_all.answered += 1; out.get_all.sizes.push(parameters.length);
    out.values = Object.fromEntries(parameters.map((p) => [p.name, p.value]));
    if (!setSent) {
      setSent = true; out.set[setName] = { answer: null };
      client.setParameters([{ name: setName, value: +setValue, type: "float64" }], "set-gain");
    }
  } else if (id === "set-gain") {
    out.set[setName].answer = (parameters.find((p) => p.name === setName) ?? {}).value ?? null;
  } else if (id === undefined) {
    for (const p of parameters) out.updates[p.name] = p.value;
  }
  const fresh = parameters.map((p) => p.name).filter((n) => !seen.has(n));
  fresh.forEach((n) => seen.add(n));
  if (fresh.length && caps.includes("parametersSubscribe")) {
    out.subscribed_updates += fresh.length; client.subscribeParameterUpdates(fresh);
  }
});
client.on("status", (s) => out.statuses.push({ level: s.level, message: s.message }));
setTimeout(() => { console.error("timeout: " + JSON.stringify(out)); process.exit(1); }, 200000);
"""


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
def test_the_apps_requests_through_the_foxglove_ws_protocol_client(live, ws_protocol_dir):
    url, env = live[0], _env(live[3])
    (ws_protocol_dir / "app.js").write_text(JS_APP)
    r = subprocess.run(["node", "app.js", url, ",".join(APP_TOPICS), str(APP_WINDOWS), str(APP_WINDOW_S),
                        str(APP_EVERY_S), K_I, "5.5"], cwd=ws_protocol_dir, capture_output=True, text=True,
                       timeout=240)
    assert r.returncode == 0, r.stderr
    _check_app_run(json.loads(r.stdout), 5.5, env)


QOS_PROBE = r"""
import sys, time, rclpy
from rclpy.node import Node
rclpy.init()
n = Node("qos_probe")
end = time.monotonic() + 60
while time.monotonic() < end:
    subs = [s for s in n.get_subscriptions_info_by_topic("/joint_states") if s.node_name == "foxglove_bridge"]
    if subs:
        q = subs[0].qos_profile
        print(q.reliability.name, q.history.name, flush=True)
        break
    time.sleep(0.2)
"""


class StallingClient:
    """A websockets client in a thread: subscribes to every channel, reads until it has
    ``n`` messages, then reads nothing until :meth:`close`."""

    def __init__(self, url: str, n: int = 50):
        self.url, self.n = url, n
        self.receiving, self.done = threading.Event(), threading.Event()
        self.error = None
        threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True).start()

    async def _run(self):
        try:
            ws = await _connect(self.url, "foxglove.sdk.v1")
            chans = await _advertised(ws, PROJECT_TOPICS)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": c["id"]} for i, c in enumerate(chans.values())]}))
            got = 0
            while got < self.n:
                got += isinstance(await asyncio.wait_for(ws.recv(), 120), bytes)
            self.receiving.set()
            while not self.done.is_set():  # stalled: nothing read, the socket fills
                await asyncio.sleep(0.2)
            ws.transport.abort()  # gone without a closing handshake
        except Exception as err:  # reported by the test
            self.error = err
            self.receiving.set()

    def close(self):
        self.done.set()


def _progress(lines: Lines, above: float, after: int, timeout: float) -> float:
    """The plant time of the first progress line after line ``after`` showing more than ``above``."""
    end = time.monotonic() + timeout
    while True:
        m = lines.wait_for(r"^t = +([\d.]+) s", timeout=max(end - time.monotonic(), 0.1), after=after)
        with lines.cond:
            ts = [float(x.group(1)) for x in (re.search(r"^t = +([\d.]+) s", ln) for ln in lines.lines[after:]) if x]
        if ts and max(ts) > above:
            return max(ts)
        assert time.monotonic() < end, f"plant time stayed at or below {above} s"
        after = len(lines.lines)


@pytest.mark.ros
@pytest.mark.slow
def test_stalled_client_and_stopped_bridge_do_not_hold_the_sim_clock_graph(ros_env):
    """On the sim clock the streams are keep-all writers that wait for keep-all readers.
    The bridge reads best effort, keep last: a client subscribed to everything that stalls
    (then vanishes without closing), and the bridge process itself stopped (SIGSTOP), leave
    the plant's time advancing, and the bridge serves the next client."""
    graph, graph_out = _start([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", "600"], ros_env)
    bridge, bridge_out = _start([PY, "-m", "dualarm_ros.foxglove", "--port", "0", "--ros-args", "-p",
                                 "use_sim_time:=true"], ros_env)
    client = None
    try:
        port = bridge_out.wait_for(r"serving ws://localhost:(\d+)").group(1)
        url = f"ws://127.0.0.1:{port}"
        client = StallingClient(url)
        assert client.receiving.wait(300) and client.error is None, client.error
        probe = subprocess.run([PY, "-c", QOS_PROBE], env=ros_env, capture_output=True, text=True, timeout=120)
        assert probe.stdout.split()[:1] == ["BEST_EFFORT"] and "KEEP_ALL" not in probe.stdout, probe.stdout
        n = len(graph_out.lines)
        t = _progress(graph_out, 0.0, 0, 300)
        bridge.send_signal(signal.SIGSTOP)
        try:
            _progress(graph_out, t + 1.0, n, 300)  # the client stalled, the bridge stopped
        finally:
            bridge.send_signal(signal.SIGCONT)
        client.close()
        n = len(graph_out.lines)
        t = _progress(graph_out, t + 1.0, n, 300)
        _progress(graph_out, t + 1.0, len(graph_out.lines), 300)  # the client gone
        again = StallingClient(url, n=20)
        assert again.receiving.wait(300) and again.error is None, again.error
        again.close()
    finally:
        if client is not None:
            client.close()
        _stop(bridge, graph)


# ------------------------------------------------------------------ run_all --foxglove
def test_run_all_refuses_a_bad_foxglove_port_before_anything_starts(ros_env, tmp_path):
    r = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--foxglove", "70000", "-o", str(tmp_path)], env=ros_env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "run_all: --foxglove 70000: port 70000 is out of range: 0 to 65535" in r.stderr
    assert "Traceback" not in r.stderr and "serving" not in r.stdout


@pytest.mark.wall
@pytest.mark.ros
@pytest.mark.slow
def test_run_all_foxglove_serves_the_graph_and_the_scene(ros_env, tmp_path):
    graph, out = _start([PY, "-m", "dualarm_ros.run_all", "--clock", "wall", "--duration", "60", "--foxglove", "0",
                         "-o", str(tmp_path)], ros_env)
    try:
        port = int(out.wait_for(r"foxglove: serving ws://localhost:(\d+)").group(1))

        async def go():
            ws = await _connect(f"ws://127.0.0.1:{port}", "foxglove.websocket.v1")
            try:
                chans = await _advertised(ws, PROJECT_TOPICS)
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 1, "channelId": chans["/joint_states"]["id"]}]}))
                return await _collect(ws, {1}, 20)
            finally:
                await ws.close()

        got = asyncio.run(go())
        assert len(got[1]) >= 20
    finally:
        _stop(graph)
    assert graph.returncode in (0, 130), out.lines[-5:]
    from dualarm_sim.params.scenario import load_scenario

    from dualarm_ros.foxglove.layout import LAYOUT_FILE, text

    assert (tmp_path / LAYOUT_FILE).read_text() == text(load_scenario("paper")), "the running scenario's layout"
