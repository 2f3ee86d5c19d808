"""The Foxglove bridge: the running graph, live, over the Foxglove WebSocket protocol.

``python -m dualarm_ros.foxglove [--port 8765] [--host 127.0.0.1] [--allow-origin ORIGIN ...] [--read-only] [--ros-args ...]``

Every topic of the graph (the project's, ``/viz/markers``, ``/parameter_events``,
``/rosout``) is advertised as a channel with message encoding ``cdr`` and its ``ros2msg``
schema, the text rosbag2 stores (:func:`dualarm_ros.bag.message_definition`); the bytes a
client receives are the CDR bytes the bridge took from DDS, untouched. The parameters
capability maps onto the graph nodes' ROS parameters (:mod:`.parameters`; writes only to
the schema's parameters, none with ``--read-only``); both subprotocol names are accepted on
one port (:mod:`.proxy`), from no ``Origin`` or an allowed one only, within the limits of
:mod:`.access`.

Why it cannot disturb the loop:

* A ROS subscription exists only while some client subscribes to its channel (the
  sdk's ``on_subscribe``/``on_unsubscribe``); with no client the bridge adds no reader
  to any stream.
* Its readers keep last, never keep all: best effort for the streams (never acknowledged,
  so no writer ever waits for the bridge, even on the sim clock where the streams are
  keep-all writers that wait for keep-all readers), reliable and transient local only for
  latched topics (the reference windows), whose writers keep last too.
* A client never reaches the ROS side: messages go to the sdk's per-client queues, which
  drop a slow client's oldest data; the receive loop never waits for a client.
* Its own process, set up as the recorder is (the discovery profile, the launcher's
  lifeline: it stops when ``run_all`` dies; signals that only set a flag; the recorder's
  lean receive loop: an rcl wait set, batches, no executor), but on UDP only, whatever the
  clock: a reader on shared memory that is stopped makes the writer's ``publish`` wait 2 s
  on its port (``runtime/transport.py``; measured with the bridge SIGSTOPped beside the
  lockstep graph: plant time stood still for 2-3 s, then ran at a third of its pace).
"""

from __future__ import annotations

import os
import sys
import time

from dualarm_sim.cli import command, parser

from ..runtime.shm_ports import clear_before_init
from .access import DEFAULT_ORIGINS, OriginPolicy
from .proxy import SUBPROTOCOLS, SubprotocolProxy

#: The default public port (the Foxglove app's default for a WebSocket connection).
DEFAULT_PORT = 8765
#: Reader depth of a stream: 50 ms of a 1 kHz topic, for a bridge that is scheduled late.
STREAM_DEPTH = 50
#: Reader depth of a latched topic (the reference keeps its windows ahead of now).
LATCHED_DEPTH = 100
#: How often the graph's topics are looked up (s).
DISCOVERY_S = 0.5
#: One wake-up per batch, not per message (s): 1 kHz streams arrive a few at a time.
COALESCE_S = 0.005
#: Sim clock: the server time is sent to clients at most this often (wall s).
TIME_EVERY_S = 0.02

EXAMPLES = [
    "dualarm-foxglove                 # ws://127.0.0.1:8765",
    "dualarm-foxglove --port 9000 --host 0.0.0.0",
    "dualarm-foxglove --allow-origin http://localhost:8080 --read-only",
    "dualarm-foxglove --ros-args -p use_sim_time:=true   # a graph on the sim clock",
]


def check_listen(host: str, port: int) -> str | None:
    """Why the bridge could not listen on ``host:port`` (None: it can), for a launcher to
    refuse ``--foxglove`` before it starts anything.

    >>> check_listen("127.0.0.1", 0) is None
    True
    >>> check_listen("127.0.0.1", 70000)
    'port 70000 is out of range: 0 to 65535'
    """
    import socket

    if not 0 <= port <= 65535:
        return f"port {port} is out of range: 0 to 65535"
    try:
        with socket.create_server((host, port)):
            return None
    except OSError as err:
        return f"cannot listen on {host}:{port}: {err.strerror or err}"


def reader_qos(latched: bool):
    """The bridge's reader QoS: keep last; best effort, or reliable transient local if latched."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if latched:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LATCHED_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


class Topic:
    """One graph topic: its Foxglove channel and, while a client wants it, its ROS subscription."""

    __slots__ = ("name", "type_name", "channel", "cls", "sub", "take", "count", "seen")

    def __init__(self, name, type_name, channel, cls):
        self.name, self.type_name, self.channel, self.cls = name, type_name, channel, cls
        self.sub = self.take = None
        self.count = 0          # messages forwarded
        self.seen = True        # listed in the last discovery pass


class Bridge:
    """The ROS side: discovery, channels, lazy subscriptions and the receive loop (main thread)."""

    def __init__(self, node, server, sim_time: bool):
        self.node, self.server, self.sim_time = node, server, sim_time
        self.topics: dict[str, Topic] = {}
        self.stop = False
        self.dirty = True       # a client subscribed or unsubscribed: reconcile the subscriptions
        self.sim_ns = 0
        self._last_time = 0.0
        self._ws = None
        self._warned: set[str] = set()
        self.retired = 0        # messages forwarded on topics since gone from the graph
        self.params = None      # the GraphParameters and ParameterService (stopped at the end)
        self.service = None

    # ------------------------------------------------------------------ discovery
    def discover(self) -> None:
        """A channel for every topic with one type; a topic gone from the graph loses its channel."""
        for t in self.topics.values():
            t.seen = False
        for name, types in self.node.get_topic_names_and_types():
            t = self.topics.get(name)
            if t is not None:
                t.seen = True
            elif len(types) == 1:
                self._advertise(name, types[0])
        for name in [n for n, t in self.topics.items() if not t.seen]:
            self._unsubscribe(self.topics[name])
            gone = self.topics.pop(name)
            self.retired += gone.count
            gone.channel.close()

    def _advertise(self, name: str, type_name: str) -> None:
        import foxglove

        from ..bag import BagError, message_definition
        from ..runtime.messages import get_message

        try:
            cls = get_message(type_name)  # first: a type not in the ament index is refused unread
            schema = message_definition(type_name)
        except (BagError, ValueError) as err:
            if name not in self._warned:
                self._warned.add(name)
                print(f"foxglove: {name} not served: {err}", file=sys.stderr,
                      flush=True)
            return
        channel = foxglove.Channel(name, message_encoding="cdr", schema=foxglove.Schema(
            name=type_name, encoding="ros2msg", data=schema.encode()))
        self.topics[name] = Topic(name, type_name, channel, cls)

    # -------------------------------------------------------------- subscriptions
    def wanted(self, t: Topic) -> bool:
        """Whether ``t`` needs its ROS subscription: a client has it, or it is the sim clock."""
        return t.channel.has_sinks() or (self.sim_time and t.name == "/clock")

    def reconcile(self) -> None:
        """Subscribe to what clients want, unsubscribe from what none wants any longer."""
        self.dirty = False
        for t in self.topics.values():
            if self.wanted(t) and t.sub is None:
                self._subscribe(t)
            elif not self.wanted(t) and t.sub is not None:
                self._unsubscribe(t)

    def _subscribe(self, t: Topic) -> None:
        from rclpy.qos import DurabilityPolicy

        from ..runtime.rcl import taker

        pubs = self.node.get_publishers_info_by_topic(t.name)
        latched = bool(pubs) and all(
            int(p.qos_profile.durability) == int(DurabilityPolicy.TRANSIENT_LOCAL) for p in pubs)
        t.sub = self.node.create_subscription(t.cls, t.name, lambda _m: None, reader_qos(latched), raw=True)
        t.take = taker(t.sub.handle)
        self._ws = None

    def _unsubscribe(self, t: Topic) -> None:
        if t.sub is not None:
            self.node.destroy_subscription(t.sub)
            t.sub = t.take = None
            self._ws = None

    # --------------------------------------------------------------- receive loop
    def spin(self) -> None:
        """Until :attr:`stop`: discover, reconcile, wait for messages, forward them."""
        from ..runtime.rcl import SubscriptionWaitSet

        next_discovery = 0.0
        while not self.stop:
            now = time.monotonic()
            if now >= next_discovery:
                self.discover()
                self.dirty = True
                next_discovery = now + DISCOVERY_S
            if self.dirty:
                self.reconcile()
            active = [t for t in self.topics.values() if t.sub is not None]
            if not active:
                time.sleep(0.05)
                continue
            if self._ws is None:
                self._ws = SubscriptionWaitSet([t.sub.handle for t in active], self.node.context.handle)
            self._ws.wait(50_000_000)  # GIL released; a stop request is seen within 50 ms
            time.sleep(COALESCE_S)
            self.drain(active)

    def drain(self, active: list[Topic]) -> None:
        """Take every queued message and log its bytes on its channel."""
        for t in active:
            take, cls, log = t.take, t.cls, t.channel.log
            clock = self.sim_time and t.name == "/clock"
            while True:
                r = take(cls, True)
                if r is None:
                    break
                data, info = r
                if clock:
                    self._clock(data)
                log(data, log_time=self.sim_ns if self.sim_time else info["received_timestamp"])
                t.count += 1

    def _clock(self, data: bytes) -> None:
        import struct

        sec, nsec = struct.unpack_from("<iI", data, 4)  # after the 4-byte CDR header
        self.sim_ns = sec * 1_000_000_000 + nsec
        now = time.monotonic()
        if now - self._last_time >= TIME_EVERY_S:
            self._last_time = now
            self.server.broadcast_time(self.sim_ns)


class Listener:
    """The sdk's callbacks (its threads, inside a client's connection task): subscriptions
    flag the bridge, nothing more. Parameter requests never get here: the proxy answers them
    (:mod:`.parameters`); the two below are what the sdk would answer with if one did."""

    def __init__(self, bridge_ref: dict):
        self.ref = bridge_ref

    def _flag(self) -> None:
        bridge = self.ref.get("bridge")
        if bridge is not None:
            bridge.dirty = True

    def on_subscribe(self, client, channel) -> None:
        self._flag()

    def on_unsubscribe(self, client, channel) -> None:
        self._flag()

    def on_get_parameters(self, client, param_names, request_id=None):
        return []

    def on_set_parameters(self, client, parameters, request_id=None):
        return []


def _parse(argv):
    ap = parser("dualarm-foxglove", __doc__.split("\n")[0], EXAMPLES)
    ap.add_argument("--port", type=int, default=DEFAULT_PORT,
                    help="public TCP port for Foxglove clients (0: any free port)")
    ap.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (0.0.0.0: every interface; the protocol has no authentication)")
    ap.add_argument("--allow-origin", "--foxglove-allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="also accept browser pages of this origin (scheme://host[:port]; repeatable). Always "
                         "accepted: no Origin (desktop apps, scripts), " + ", ".join(DEFAULT_ORIGINS))
    ap.add_argument("--read-only", "--foxglove-read-only", action="store_true",
                    help="refuse every parameter set (gets still answered)")
    args = ap.parse_args(argv)
    if not 0 <= args.port <= 65535:
        ap.error(f"--port = {args.port} is out of range: 0 to 65535")
    try:
        args.origins = OriginPolicy(args.allow_origin)
    except ValueError as err:
        ap.error(str(err))
    return args


def _start(node, params_node, args):
    """The sdk's server on a private loopback port and the proxy on the public one."""
    import foxglove
    from foxglove.websocket import Capability

    from .graph_parameters import GraphParameters
    from .parameters import ParameterService

    sim_time = bool(node.get_parameter("use_sim_time").value)
    params = GraphParameters(params_node, exclude={node.get_fully_qualified_name(),
                                                   params_node.get_fully_qualified_name()})
    service = ParameterService(params, read_only=args.read_only)
    ref: dict = {}
    caps = [Capability.Parameters] + ([Capability.Time] if sim_time else [])
    server = foxglove.start_server(name="dualarm", host="127.0.0.1", port=0, capabilities=caps,
                                   server_listener=Listener(ref), supported_encodings=["cdr"])
    proxy = SubprotocolProxy(args.host, args.port, server.port, handler=service, origins=args.origins)
    try:
        proxy.start()
    except OSError as err:
        server.stop()
        why = os.strerror(err.errno) if err.errno else str(err)  # asyncio's strerror repeats the address
        raise OSError(f"cannot listen on {args.host}:{args.port}: {why}") from None
    bridge = Bridge(node, server, sim_time)
    ref.update(bridge=bridge, server=server)
    params.start()
    bridge.params, bridge.service = params, service
    return bridge, server, proxy


@command
def main(argv=None) -> int:
    """Serve the graph until SIGINT/SIGTERM or the launcher's death; 0, or 2 if it cannot start."""
    from ..runtime.arguments import split_ros_args

    ours, ros_args = split_ros_args(argv)
    args = _parse(ours)
    try:
        import foxglove  # noqa: F401
    except ImportError:
        print("foxglove: the bridge needs the foxglove-sdk package, a dependency of dualarm that is not "
              "installed: pip install --force-reinstall dualarm (or pip install foxglove-sdk)", file=sys.stderr)
        return 2

    from ..runtime import lifeline
    from ..runtime.process import dump_stacks_on_sigusr1
    from ..runtime.transport import TRANSPORT_ENV, discovery_profile, loop_transport

    # Before rclpy.init: the observers' longer discovery announcements, and UDP only on every
    # clock (DUALARM_TRANSPORT ignored): a bridge stopped or starved while it was a
    # shared-memory reader held the lockstep plant for 2 s at a time (runtime/transport.py).
    extra = discovery_profile()
    extra.update(loop_transport({k: v for k, v in os.environ.items() if k != TRANSPORT_ENV}))
    os.environ.update(extra)
    import rclpy
    from rclpy.node import Node

    from ..runtime.parameters import hold_use_sim_time

    dump_stacks_on_sigusr1()
    clear_before_init("foxglove")
    rclpy.init(args=["foxglove"] + ros_args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    lifeline.install("foxglove", patient=True)
    node, params_node = Node("foxglove_bridge"), Node("foxglove_bridge_parameters")
    for n in (node, params_node):
        hold_use_sim_time(n)  # the bridge's clock is chosen once (bridge.sim_time)
    try:
        bridge, server, proxy = _start(node, params_node, args)
    except OSError as err:
        print(f"foxglove: {err}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    lifeline.stops(bridge)
    shown = "localhost" if args.host in ("127.0.0.1", "localhost") else args.host
    print(f"foxglove: serving ws://{shown}:{proxy.port} (subprotocols {', '.join(SUBPROTOCOLS)}; "
          f"{'sim' if bridge.sim_time else 'wall'} clock); open Foxglove, 'Open connection', "
          f"Foxglove WebSocket, this address", flush=True)
    t0 = time.monotonic()
    try:
        bridge.spin()
    finally:
        server.stop()  # first: it closes its clients' connections, which the proxy relays
        proxy.stop()
        bridge.service.stop()
        bridge.params.stop()
    wall = time.monotonic() - t0
    total = bridge.retired + sum(t.count for t in bridge.topics.values())
    print(f"foxglove: {total} messages forwarded in {wall:.1f} s, {proxy.connections} client connections, CPU {time.process_time():.2f} s", flush=True)
    for n in (node, params_node):
        n.destroy_node()
    try:
        rclpy.try_shutdown()
    except Exception:
        pass
    return 0
