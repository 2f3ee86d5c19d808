"""The recorder node: every project topic into a rosbag2-compatible MCAP bag.

``python -m dualarm_ros.record DIR [--topics T ...] [--ros-args ...]``
``python -m dualarm_ros.record --repair DIR``

Records serialized CDR bytes exactly as received (``raw``: no decode, no re-encode) into
``DIR`` in the layout ``ros2 bag record -s mcap`` (Jazzy) writes (see
:mod:`dualarm_ros.bag`), so ``ros2 bag info/play``, Foxglove, ``rosbags`` and
``mcap-ros2-support`` open it. ``run_all --record DIR`` starts it with the graph.

Topics: all the project's topics by default (``/joint_states``, ``/arm<i>/wrench``,
``/object/state``, ``/joint_commands``, ``/effort_controller/commands`` (if
``graph.publish_multiarray``), ``/controller/state``, ``/reference/trajectory``, ``/reference/internal_force``,
``/diagnostics``, ``/clock``, the wall clock's ``/joint_states_throttle`` and
``/arm<i>/wrench_throttle``, ``/parameter_events``, so every live parameter change is in
the bag); ``--topics`` records a subset. The fixed ones are subscribed
at start-up, before any publisher exists, so the first message is never missed (the
lockstep plant waits for the recorder's subscriptions, ``observers``); further
``/arm<i>/wrench`` topics are picked up from the graph. A topic enters the bag with its
first message or when its publisher is discovered, with the publishers' offered QoS and
type hash from ``get_publishers_info_by_topic``.

Times: log time is the receive time (the DDS ``received_timestamp``), or with
``use_sim_time:=true`` the sim time at receipt (the latest ``/clock``), as rosbag2 does;
publish time is the DDS ``source_timestamp``; ``sequence`` is the publisher's DDS sequence
number, which makes every lost message visible.

Why no executor: rclpy's executors cost about 200 us of CPU per message; this node waits on
an rcl wait set, drains every subscription in a batch, and hands the bytes to a writer
thread (the MCAP encoding and zstd compression). Subscriptions are reliable, keep all (a sample
stays queued until taken; on the sim clock the graph waits for a recorder that falls behind).

Reliability: SIGINT/SIGTERM finish the bag (MCAP summary, ``metadata.yaml``). The open
chunk is closed every ``--flush-interval`` s (and at ``--chunk-size``), so after a SIGKILL
everything but the last chunk is readable; ``--repair DIR`` then rebuilds the summary and
``metadata.yaml``. A bag directory that exists (non-empty), cannot be written or lacks
``--min-free-mb`` of free space is refused at start-up with the path and the reason (exit
2); a write error later stops the recorder with the path and the error (exit 1).
"""

from __future__ import annotations

import json
import os
import queue
import re
import struct
import sys
import threading
import time
from pathlib import Path

from dualarm_sim.cli import command
from dualarm_sim.recordings.metadata import RUN_INFO_KEY

from .runtime.rcl import SubscriptionWaitSet, taker
from .runtime.shm_ports import clear_before_init
from .runtime.topics import OBSERVER_DEPTH, RECORDER_NODE, observer_qos
from .bag.metadata import RUN_INFO_ENV
from .bag import CHUNK_BYTES, COMPRESSION, MIN_FREE_BYTES, BagError, BagWriter, qos_node, repair

#: The project's topics with their types (msg_docs/), in subscription order. The three the
#: lockstep plant counts before it starts (/joint_states, /object/state, /controller/state)
#: come last, so every other subscription is announced before the plant can start.
PROJECT_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",   # every node's declarations and sets
    "/reference/trajectory": "trajectory_msgs/msg/JointTrajectory",
    "/reference/internal_force": "trajectory_msgs/msg/JointTrajectory",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/viz/markers": "visualization_msgs/msg/MarkerArray",        # the 3D scene (viz node), for Foxglove
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
    "/controller/state": "sensor_msgs/msg/JointState",
    "/joint_states_throttle": "sensor_msgs/msg/JointState",     # wall clock: graph.throttle_rate
    "/object/state": "nav_msgs/msg/Odometry",
    "/joint_states": "sensor_msgs/msg/JointState",
}
WRENCH = re.compile(r"^/arm(\d+)/wrench(_throttle)?$")
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
LATCHED = {"/reference/trajectory", "/reference/internal_force"}
GATED = ("/controller/state", "/object/state", "/joint_states")
#: How long the receive loop lets a burst arrive after each wake-up (s), per clock.
COALESCE_WALL_S, COALESCE_SIM_S = 0.010, 0.002
DEPTH = OBSERVER_DEPTH  # the deepest reader queue of the graph: 1 s of a 1 kHz stream


def project_topics(arms: int) -> dict:
    """Topic -> type of everything the graph publishes with ``arms`` arms, gated ones last."""
    out = {t: ty for t, ty in PROJECT_TOPICS.items() if t not in GATED}
    out.update({f"/arm{i + 1}/wrench{s}": WRENCH_TYPE for i in range(arms) for s in ("", "_throttle")})
    out.update({t: PROJECT_TOPICS[t] for t in GATED})
    return out


def is_project_topic(name: str) -> bool:
    return name in PROJECT_TOPICS or bool(WRENCH.match(name))


class Sub:
    """One subscription and its bookkeeping (owned by the receive thread)."""

    __slots__ = ("topic", "type_name", "cls", "sub", "handle", "take", "record", "meta", "channel", "count",
                 "first_seq", "last_seq", "gaps", "out_of_order", "bytes", "pubs")

    def __init__(self, topic, type_name, cls, sub, record=True):
        self.topic, self.type_name, self.cls, self.sub = topic, type_name, cls, sub
        self.handle = sub.handle
        self.take = taker(sub.handle)
        self.record = record
        self.meta = None        # (offered QoS profiles, type hash): set before the first write
        self.channel = None     # MCAP channel id: given when the topic is queued for registration
        self.count = 0
        self.first_seq = self.last_seq = None
        self.gaps = 0           # messages missing between consecutive sequence numbers
        self.out_of_order = 0
        self.bytes = 0
        self.pubs = 0           # most publishers seen at once (sequence gaps only mean loss with one)

    def stats(self) -> dict:
        return {"received": self.count, "first_seq": self.first_seq, "last_seq": self.last_seq,
                "seq_gaps": self.gaps, "out_of_order": self.out_of_order, "bytes": self.bytes,
                "publishers": self.pubs}


class Recorder:
    """The node plus its lean receive loop (main thread) and writer thread."""

    def __init__(self, bag: BagWriter, topics: list[str] | None, flush_interval: float,
                 coalesce: float | None = None):
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy

        self.bag = bag
        from .runtime.parameters import hold_use_sim_time

        self.node = Node(RECORDER_NODE.lstrip("/"))
        self.node.declare_parameter("arms", 2)
        hold_use_sim_time(self.node)  # its log times follow the clock it started on
        self.use_sim_time = bool(self.node.get_parameter("use_sim_time").value)
        self.only = set(topics) if topics else None
        self.flush_interval = flush_interval
        # After each wake-up the loop waits this long for the burst to arrive, so it takes
        # a batch per wake-up. On the wall clock 10 ms (100 wake-ups a second for 7,000
        # messages; its thread 7.5-8.5 % of a core against 11-12 % at 2 ms, two runs each);
        # on the sim clock 2 ms, since the lockstep waits for its keep-all readers.
        if coalesce is None:
            coalesce = COALESCE_SIM_S if self.use_sim_time else COALESCE_WALL_S
        self.coalesce = coalesce
        self.qos = {d: observer_qos(d) for d in (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL)}
        self._Durability = DurabilityPolicy
        self.subs: list[Sub] = []
        self.by_topic: dict[str, Sub] = {}
        self.sim_ns = 0
        self.stop = False
        self.error: str | None = None
        self.q: queue.SimpleQueue = queue.SimpleQueue()  # Sub (register it), batch list, None (stop)
        self.channels = 0  # channel ids given so far (the writer's are 1, 2, ... in registration order)
        self.received = 0
        wanted = project_topics(int(self.node.get_parameter("arms").value))
        if self.only:
            for t in self.only:
                if t not in wanted and not is_project_topic(t):
                    wanted[t] = None  # an unknown type: taken from the graph when it appears
        for topic, type_name in wanted.items():
            if type_name is not None and (self.only is None or topic in self.only):
                self._subscribe(topic, type_name)
        if self.use_sim_time and "/clock" not in self.by_topic:
            self._subscribe("/clock", PROJECT_TOPICS["/clock"], record=False)  # for log times only
        self.wanted_unknown = {t for t, ty in wanted.items() if ty is None}
        self.refused: set[str] = set()  # topics whose advertised type get_message refused
        self.writer = threading.Thread(target=self._write_loop, name="bag-writer", daemon=True)
        self.writer.start()

    # ------------------------------------------------------------ subscriptions
    def _subscribe(self, topic: str, type_name: str, record: bool = True) -> Sub:
        from .runtime.messages import get_message

        cls = get_message(type_name)
        pubs = self.node.get_publishers_info_by_topic(topic)
        latched = topic in LATCHED or (pubs and all(
            int(p.qos_profile.durability) == int(self._Durability.TRANSIENT_LOCAL) for p in pubs))
        qos = self.qos[self._Durability.TRANSIENT_LOCAL if latched else self._Durability.VOLATILE]
        sub = self.node.create_subscription(cls, topic, lambda _m: None, qos, raw=True)
        s = Sub(topic, type_name, cls, sub, record)
        self.subs.append(s)
        self.by_topic[topic] = s
        self._ws = None  # rebuild the wait set
        return s

    def _publisher_meta(self, s: Sub) -> None:
        pubs = self.node.get_publishers_info_by_topic(s.topic)
        hashes = {str(p.topic_type_hash) for p in pubs if str(p.topic_type_hash).startswith("RIHS")}
        s.meta = ([qos_node(p.qos_profile) for p in pubs], hashes.pop() if len(hashes) == 1 else "")
        s.pubs = max(s.pubs, len(pubs))

    def discover(self) -> None:
        """Subscribe to project topics that appeared; register topics whose publishers appeared."""
        for name, types in self.node.get_topic_names_and_types():
            s = self.by_topic.get(name)
            if s is None:
                wanted = (self.only is None and is_project_topic(name)) or \
                         (self.only is not None and name in self.only)
                if wanted and len(types) == 1 and name not in self.refused:
                    try:
                        s = self._subscribe(name, types[0])
                    except ValueError as err:  # a type the graph advertises that is not installed
                        self.refused.add(name)
                        print(f"record: {name} not recorded: {err}", file=sys.stderr, flush=True)
                        continue
                    self.wanted_unknown.discard(name)
                else:
                    continue
            n = self.node.count_publishers(name)
            s.pubs = max(s.pubs, n)
            if s.record and s.meta is None and n > 0:
                self._register(s)  # rosbag2 lists a topic even if it stays silent

    def _register(self, s: Sub) -> None:
        """Queue the topic's registration (schema, channel) ahead of its first message and
        give it the channel id the writer will give it."""
        self._publisher_meta(s)
        self.channels += 1
        s.channel = self.channels
        self.q.put(s)

    # -------------------------------------------------------------- receive loop
    def spin(self) -> None:
        ctx = self.node.context
        next_discovery = 0.0
        self._ws = None
        while not self.stop and self.error is None:
            now = time.monotonic()
            if now >= next_discovery:
                self.discover()
                next_discovery = now + 0.25
            if self._ws is None:
                self._ws = SubscriptionWaitSet([s.handle for s in self.subs], ctx.handle)
            self._ws.wait(50_000_000)  # GIL released; signals are handled within 50 ms
            if self.coalesce:
                time.sleep(self.coalesce)  # let a burst arrive: one wake-up per batch, not per message
            self.drain()

    def drain(self) -> None:
        """Take every waiting message of every subscription; queue them as one batch of
        ``(channel id, log_ns, publish_ns, sequence & 0xFFFFFFFF, data)`` for the writer."""
        batch = []
        append = batch.append
        use_sim = self.use_sim_time
        for s in self.subs:
            take, cls = s.take, s.cls
            r = take(cls, True)
            if r is None:
                continue
            if s.meta is None and s.record:
                self._register(s)
            cid, record, clock = s.channel, s.record, use_sim and s.topic == "/clock"
            last = s.last_seq
            n = nbytes = 0
            while r is not None:
                data, info = r
                seq = info.get("publication_sequence_number")
                if seq is not None:
                    if last is None:
                        s.first_seq = seq
                    elif seq > last + 1:
                        s.gaps += seq - last - 1
                    elif seq <= last:
                        s.out_of_order += 1
                    last = seq
                if clock:
                    sec, nsec = struct.unpack_from("<iI", data, 4)
                    self.sim_ns = sec * 1_000_000_000 + nsec
                if record:
                    n += 1
                    nbytes += len(data)
                    append((cid, self.sim_ns if use_sim else info["received_timestamp"], info["source_timestamp"],
                            (seq or 0) & 0xFFFFFFFF, data))
                r = take(cls, True)
            s.last_seq = last
            s.count += n
            s.bytes += nbytes
        if batch:
            self.received += len(batch)
            self.q.put(batch)

    # -------------------------------------------------------------- writer thread
    def _write_loop(self) -> None:
        from .runtime.process import name_os_thread

        name_os_thread("bag-writer")
        bag = self.bag
        last_flush = time.monotonic()
        try:
            while True:
                try:
                    item = self.q.get(timeout=0.2)
                except queue.Empty:
                    item = ()
                if item is None:
                    break
                if isinstance(item, Sub):
                    qos, h = item.meta
                    cid = bag.add_topic(item.topic, item.type_name, qos, h)
                    if cid != item.channel:
                        raise RuntimeError(f"channel id {cid} for {item.topic}, the receive loop gave {item.channel}")
                elif item:
                    bag.write_batch(item)
                if time.monotonic() - last_flush >= self.flush_interval:
                    bag.flush()
                    last_flush = time.monotonic()
        except Exception as err:  # disk full, I/O error: say so and stop recording
            self.error = f"writing {bag.path} failed: {type(err).__name__}: {err}"
            self.stop = True

    def finish(self) -> dict:
        """Drain what is still queued, close the bag; returns per-topic statistics."""
        if self.error is None:
            try:
                self.drain()
            except Exception:
                pass
        self.q.put(None)
        self.writer.join()
        stats = {s.topic: s.stats() for s in self.subs if s.record and (s.count or s.meta)}
        self.bag.custom_data["dualarm.recorder_stats"] = json.dumps(stats, separators=(",", ":"))
        if os.environ.get(RUN_INFO_ENV):  # run_all's scenario, overrides, clock, duration
            self.bag.custom_data[RUN_INFO_KEY] = os.environ[RUN_INFO_ENV]
        if self.error is None:
            try:
                self.bag.close()
            except BagError as err:
                self.error = str(err)
        return stats


def _parse(argv):
    from dualarm_sim.cli import parser

    ap = parser("dualarm-record", __doc__.split("\n")[0],
                ["dualarm-record out/bag --ros-args -p use_sim_time:=true",
                 "dualarm-record out/bag --topics /joint_states /parameter_events",
                 "dualarm-record --repair out/bag"])
    ap.add_argument("dir", nargs="?", type=Path, metavar="DIR",
                    help="bag directory to create (must not exist or be empty)")
    ap.add_argument("--topics", nargs="+", metavar="T",
                    help="record only these topics (default: all project topics and /parameter_events)")
    ap.add_argument("--repair", type=Path, metavar="BAG",
                    help="rebuild the MCAP summary (if missing) and metadata.yaml of a bag whose recorder was killed "
                         "(a bag directory, or one .mcap file: then only the file)")
    ap.add_argument("--compression", choices=tuple(COMPRESSION), default="zstd", help="MCAP chunk compression")
    ap.add_argument("--chunk-size", type=float, default=CHUNK_BYTES / 2**20, metavar="MiB",
                    help="uncompressed MiB per MCAP chunk")
    ap.add_argument("--flush-interval", type=float, default=1.0, metavar="S",
                    help="close the open chunk at least every S seconds, bounding what a SIGKILL loses")
    ap.add_argument("--min-free-mb", type=float, default=MIN_FREE_BYTES / 2**20, metavar="MiB",
                    help="refuse to start with less free space on the bag's file system")
    return ap.parse_args(argv)


@command
def main(argv=None) -> int:
    from .runtime.arguments import split_ros_args

    ours, ros_args = split_ros_args(argv)
    args = _parse(ours)
    if args.repair:
        try:
            rep = repair(args.repair, args.compression)
        except BagError as err:
            print(f"record: {err}", file=sys.stderr)
            return 2
        print(f"record: repaired {args.repair}: {rep['message_count']} messages"
              + (f" (MCAP rewritten; salvage stopped at: {rep['salvage_stopped_at']})" if rep["rewritten"] else
                 " (MCAP summary intact; metadata.yaml rebuilt)" if Path(args.repair).is_dir() else
                 " (MCAP summary intact: nothing to do)"), flush=True)
        return 0
    if args.dir is None:
        print("record: a bag directory is required (or --repair BAGDIR)", file=sys.stderr)
        return 2
    try:
        bag = BagWriter(args.dir, args.compression, int(args.chunk_size * 2**20), int(args.min_free_mb * 2**20))
    except BagError as err:
        print(f"record: {err}", file=sys.stderr, flush=True)
        return 2

    import rclpy

    from .runtime import levers, lifeline
    from .runtime.process import dump_stacks_on_sigusr1, quiet_gc

    try:
        gc_mode = levers.read(os.environ).gc
    except ValueError as err:
        print(f"record: {err}", file=sys.stderr, flush=True)
        return 2
    dump_stacks_on_sigusr1()
    clear_before_init("record")
    rclpy.init(args=["record"] + ros_args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    rec = None
    # A signal, or run_all gone however it died: stop, closing the bag.
    lifeline.install("record", patient=True)
    code = 0
    t0 = time.monotonic()
    try:
        rec = Recorder(bag, args.topics, args.flush_interval)
        quiet_gc(gc_mode)  # what start-up built is out of the collector's way, as in the nodes
        lifeline.stops(rec)
        rec.spin()
    except Exception as err:
        if rec is None:
            print(f"record: start-up failed: {type(err).__name__}: {err}", file=sys.stderr, flush=True)
            bag.close()
            rclpy.try_shutdown()
            return 2
        rec.error = rec.error or f"receive loop failed: {type(err).__name__}: {err}"
    stats = rec.finish()
    wall = time.monotonic() - t0
    if rec.error:
        print(f"record: ERROR: {rec.error}; stopped recording (the bag holds what was written "
              f"before; `python -m dualarm_ros.record --repair {bag.dir}` makes it readable)",
              file=sys.stderr, flush=True)
        code = 1
    total = sum(s["received"] for s in stats.values())
    gaps = sum(s["seq_gaps"] for s in stats.values() if s["publishers"] <= 1)
    cpu = time.process_time()
    size = bag.path.stat().st_size if bag.path.exists() else 0
    print(f"record: {total} messages on {len(stats)} topics in {wall:.1f} s "
          f"({total / max(wall, 1e-9):.0f} msg/s), sequence gaps {gaps}, CPU {cpu:.2f} s "
          f"({100 * cpu / max(wall, 1e-9):.0f} % of a core), {size / 2**20:.2f} MiB, bag {bag.dir}", flush=True)
    rec.node.destroy_node()
    try:
        rclpy.try_shutdown()
    except Exception:
        pass
    return code


if __name__ == "__main__":
    sys.exit(main())
