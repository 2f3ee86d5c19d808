"""``play BAG``: publish a bag's messages again, with their recorded timing, as ``ros2 bag play``.

Each message goes out as the CDR bytes recorded (a raw publish: no decode, no re-encode)
on its topic, at its log time's offset from the start of the played range divided by
``--rate``; so RViz, Foxglove, the real ``ros2 topic echo`` and this project's tools see
the run again. The publisher of a topic offers the QoS its recorded publishers offered
(the channel's ``offered_qos_profiles``, :func:`offered_qos`).

``--clock [HZ]`` publishes ``/clock`` (rosgraph_msgs/Clock) with the bag time being
played, ``HZ`` times a second (default 40, as rosbag2), for nodes with
``use_sim_time:=true``; the bag's own ``/clock`` is then not played. ``--topics`` plays a
subset, ``--start-offset S`` starts S seconds into the bag, ``--remap OLD:=NEW`` renames a
topic, ``--loop`` starts again at the end, ``--delay S`` waits before the first message
and ``--wait-for-subscribers S`` waits (up to S s) until every played topic has a
subscriber. On a terminal, as with rosbag2, Space pauses and resumes, the Right arrow (or
``s``) sends the next message while paused, the Up and Down arrows (or ``+`` and ``-``)
change the rate by 10 %, and a progress line shows the bag time.

Timing: a child process decodes the MCAP chunks ahead
(:class:`~dualarm_ros.bag.play_source.ReaderProcess`); the send loop sleeps until :data:`WAKE_EARLY_NS` before each message's due time and spins the
rest, as the nodes' deadline loop does (:mod:`dualarm_ros.runtime.loop`). At the end it
waits (up to :data:`ACK_TIMEOUT_S`) until every reliable subscriber has acknowledged
every message, so a recorder of the replay misses none. The last line
says how late the messages left: p50, p99 and max of send time minus due time
(``benchmarks.play_timing`` measures it on a 10 s sim-clock bag).
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import time
from pathlib import Path

from dualarm_sim.recordings.errors import BagError
from dualarm_sim.recordings.reader import BagTopic, bag_topics

from ..runtime import lifeline
from ..runtime.shm_ports import clear_before_init
from .play_clock import Lateness, Schedule
from .play_keys import DOWN, MAX_RATE, MIN_RATE, RIGHT, UP, Keyboard, split_keys
from .play_source import END_OF_PASS, ReaderProcess, offered_qos

HELP = "Play a bag back: its messages on their topics with the recorded timing and QoS"

#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-bag play out/bag",
    "dualarm-bag play out/bag --clock --rate 0.5 --topics /joint_states /object/state",
    "dualarm-bag play out/bag --loop --remap /joint_states:=/replay/joint_states",
]

#: rosbag2's default ``--clock`` rate (Hz).
DEFAULT_CLOCK_HZ = 40.0
#: Wake this long before a message is due and spin the rest (a sleep here wakes ~0.1 ms
#: late, 0.4 ms at p99: ``runtime/loop.py``'s ``WAKE_EARLY_NS``, with a margin for the GIL).
WAKE_EARLY_NS = 400_000
#: Waiting longer than this for the reader's next message counts as the reader being behind.
READER_LATE_NS = 500_000
#: At the end, how long to wait for reliable subscribers to acknowledge the last messages (s).
ACK_TIMEOUT_S = 10.0
_NS = 1_000_000_000


# ------------------------------------------------------------------ the command line
def _number(text: str, what: str, low: float, inclusive: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < low or (value == low and not inclusive):
        bound = f">= {low:g}" if inclusive else f"> {low:g}"
        raise argparse.ArgumentTypeError(f"{what} {text!r} is out of range: must be a number {bound}")
    return value


def positive(what: str):
    """argparse type: a number greater than 0, its error naming ``what``."""
    return lambda text: _number(text, what, 0.0, inclusive=False)


def nonnegative(what: str):
    """argparse type: a number of at least 0, its error naming ``what``."""
    return lambda text: _number(text, what, 0.0, inclusive=True)


def parse_remap(text: str) -> tuple[str, str]:
    """``OLD:=NEW`` as a pair of topic names.

    >>> parse_remap("/joint_states:=/replay/joint_states")
    ('/joint_states', '/replay/joint_states')
    >>> parse_remap("/a=/b")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: --remap '/a=/b' is not OLD:=NEW (two topic names, e.g. /a:=/b)
    """
    old, sep, new = text.partition(":=")
    if not sep or not old.strip() or not new.strip():
        raise argparse.ArgumentTypeError(f"--remap {text!r} is not OLD:=NEW (two topic names, e.g. /a:=/b)")
    return old.strip(), new.strip()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", type=Path, help="the bag directory (or one .mcap file)")
    parser.add_argument("-r", "--rate", type=positive("--rate"), default=1.0,
                        help="play this many times faster than recorded")
    parser.add_argument("-l", "--loop", action="store_true", help="start again at the end, until Ctrl-C")
    parser.add_argument("--topics", nargs="+", metavar="T", default=None,
                        help="play only these topics (default: every topic of the bag)")
    parser.add_argument("--start-offset", type=nonnegative("--start-offset"), default=0.0, metavar="S",
                        help="start S seconds after the bag's first message")
    parser.add_argument("-m", "--remap", nargs="+", type=parse_remap, default=[], metavar="OLD:=NEW",
                        help="publish topic OLD under the name NEW")
    parser.add_argument("-d", "--delay", type=nonnegative("--delay"), default=0.0, metavar="S",
                        help="wait S seconds after creating the publishers, before the first message")
    parser.add_argument("--wait-for-subscribers", type=nonnegative("--wait-for-subscribers"), default=0.0,
                        metavar="S", help="before playing, wait up to S seconds until every played "
                                          "topic has a subscriber (default: 0, do not wait)")
    parser.add_argument("--clock", type=positive("--clock"), nargs="?", const=DEFAULT_CLOCK_HZ,
                        default=None, metavar="HZ",
                        help=f"publish /clock with the bag time, HZ times a second (HZ default "
                             f"{DEFAULT_CLOCK_HZ:g}); the bag's own /clock is then not played")
    parser.add_argument("-p", "--start-paused", action="store_true",
                        help="start paused (Space resumes, Right arrow or s sends one message)")
    parser.add_argument("--disable-keyboard-controls", action="store_true",
                        help="ignore the keyboard (Space: pause/resume, Right arrow or s: step, Up/Down arrows or +/-: "
                             "rate 10 %% faster/slower)")
    parser.add_argument("--progress-rate", type=nonnegative("--progress-rate"), default=3.0, metavar="HZ",
                        help="update the progress line HZ times a second (0: no progress line; "
                             "when stdout is not a terminal, at most once a second)")


# ------------------------------------------------------------------------ the player
class Player:
    """The publishers and the send loop of one ``play``."""

    def __init__(self, node, args: argparse.Namespace, topics: dict[str, BagTopic], start_ns: int, end_ns: int):
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from ..runtime.messages import get_message
        from ..runtime.rcl import publish_waiting

        self.node, self.args = node, args
        self.start_ns, self.end_ns = start_ns, end_ns
        self.play_from = start_ns + int(args.start_offset * _NS)
        remap = dict(args.remap)
        self.pubs = {}
        for name, t in topics.items():
            pub = node.create_publisher(get_message(t.type_name), remap.get(name, name), offered_qos(t.offers, t.count))
            publish_waiting(pub, node.context)  # a keep-all reader that is full is waited for, not skipped
            self.pubs[name] = pub
        self.clock_pub = None
        if args.clock is not None:
            clock_type = get_message("rosgraph_msgs/msg/Clock")
            self.clock_pub = node.create_publisher(clock_type, "/clock", QoSProfile(
                depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.stop = False
        self.sent = 0
        self.reader_behind = 0  # messages the decoding child had not yet delivered when asked for
        self.lateness = Lateness()
        self.keyboard = Keyboard(not args.disable_keyboard_controls)
        self.tty = sys.stdout.isatty()
        self.schedule = Schedule(args.rate, self.play_from, time.monotonic_ns(), paused=args.start_paused)
        self.step = False
        self._next = {"clock": 0, "keys": 0, "progress": 0}
        rate = args.progress_rate if self.tty else min(args.progress_rate, 1.0)
        self.progress_every = int(_NS / rate) if rate > 0 else None
        self.clock_every = int(_NS / args.clock) if args.clock else None

    # ------------------------------------------------------------ waiting
    def wait_for_subscribers(self, timeout: float) -> list[str]:
        """Wait up to ``timeout`` s until every publisher has a subscriber; the topics still without."""
        end = time.monotonic() + timeout
        while not self.stop:
            missing = [t for t, p in self.pubs.items() if p.get_subscription_count() == 0]
            if not missing or time.monotonic() >= end:
                return missing
            time.sleep(0.05)
        return []

    def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` (interrupted by a stop)."""
        end = time.monotonic() + seconds
        while not self.stop and time.monotonic() < end:
            time.sleep(min(0.05, max(0.0, end - time.monotonic())))

    # ------------------------------------------------------------ slack work
    def housekeeping(self, now: int) -> None:
        """/clock, the keyboard and the progress line, each when its time has come (cheap otherwise)."""
        nxt = self._next
        if self.clock_every is not None and now >= nxt["clock"]:
            nxt["clock"] = now + self.clock_every
            ns = self.schedule.bag_now(now)
            self.clock_pub.publish(struct.pack("<4siI", b"\x00\x01\x00\x00", ns // _NS, ns % _NS))
        if self.keyboard.active and now >= nxt["keys"]:
            nxt["keys"] = now + 50_000_000
            self.on_keys(self.keyboard.keys(), now)
        if self.progress_every is not None and now >= nxt["progress"]:
            nxt["progress"] = now + self.progress_every
            self.show_progress(now)

    def on_keys(self, keys: str, now: int) -> None:
        """rosbag2's keys: Space pauses and resumes; Right arrow (or s) sends the next message
        while paused; Up and Down arrows (or + and -) change the rate by 10 %."""
        for key in split_keys(keys):
            if key == " ":
                if self.schedule.paused:
                    self.schedule.resume(now)
                else:
                    self.schedule.pause(now)
                self.show_progress(now)
            elif key in ("s", "S", RIGHT) and self.schedule.paused:
                self.step = True
            elif key in (UP, "+", DOWN, "-"):
                rate = self.schedule.rate * (1.1 if key in (UP, "+") else 1 / 1.1)
                self.schedule.set_rate(min(max(rate, MIN_RATE), MAX_RATE), now)
                self.show_progress(now)

    def progress_line(self, now: int) -> str:
        """``[RUNNING]  Bag Time: 1.234000  Duration: 1.234000/2.000000``, as rosbag2's player shows it."""
        bag_ns = min(self.schedule.bag_now(now), self.end_ns)
        state = "PAUSED " if self.schedule.paused else "RUNNING"
        return (f"[{state}]  Bag Time: {bag_ns / _NS:.6f}  "
                f"Duration: {(bag_ns - self.start_ns) / _NS:.6f}/{(self.end_ns - self.start_ns) / _NS:.6f}"
                + (f"  Rate: {self.schedule.rate:.3g}" if self.schedule.rate != self.args.rate else ""))

    def show_progress(self, now: int) -> None:
        if self.progress_every is None:
            return
        if self.tty:
            sys.stdout.write("\r" + self.progress_line(now) + "\033[K")
        else:
            sys.stdout.write(self.progress_line(now) + "\n")
        sys.stdout.flush()

    # ------------------------------------------------------------ sending
    def wait_due(self, log_ns: int) -> int | None:
        """Wait until the message of log time ``log_ns`` is due; its due time (ns), or None
        after a stop. While paused, ``s`` sends it at once."""
        while not self.stop:
            now = time.monotonic_ns()
            self.housekeeping(now)
            if self.schedule.paused:
                if self.step:
                    self.step = False
                    self.schedule.anchor_bag = log_ns
                    return now
                time.sleep(0.02)
                continue
            due = self.schedule.due(log_ns)
            remaining = due - now
            if remaining <= WAKE_EARLY_NS:
                while time.monotonic_ns() < due:
                    pass
                return due
            time.sleep(min(remaining - WAKE_EARLY_NS, 20_000_000) / _NS)
        return None

    def run(self) -> None:
        """Play the range (again and again with ``--loop``) until its end or a stop."""
        reader = ReaderProcess(self.args.bag, list(self.pubs), self.play_from, self.args.loop)
        pubs = [self.pubs[t] for t in reader.topics]
        lateness, mono, get = self.lateness, time.monotonic_ns, reader.get
        try:
            reader.prime(lambda: self.stop)
            self.schedule.restart(self.play_from, mono())
            while not self.stop:
                t_get = mono()
                item = get()
                if mono() - t_get > READER_LATE_NS:
                    self.reader_behind += 1
                if item is None:
                    break
                log_ns, index, data = item
                if index == END_OF_PASS:
                    self.schedule.restart(self.play_from, mono())
                    continue
                due = self.wait_due(log_ns)
                if due is None:
                    break
                pubs[index].publish(data)
                lateness.add(mono() - due)
                self.sent += 1
        finally:
            reader.close()
        if self.progress_every is not None and self.tty:
            sys.stdout.write("\n")

    def wait_for_acks(self, timeout: float) -> list[str]:
        """Wait up to ``timeout`` s until every reliable subscriber has acknowledged every
        message (a writer destroyed earlier takes the rest with it); the topics still unacknowledged."""
        from rclpy.duration import Duration

        end = time.monotonic() + timeout
        late = []
        for topic, pub in self.pubs.items():
            left = max(0.0, end - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * _NS))):
                late.append(topic)
        return late

    def close(self) -> None:
        self.keyboard.close()


# ------------------------------------------------------------------------ the verb
def _played_topics(args, topics: dict[str, BagTopic]) -> dict[str, BagTopic]:
    """The topics to play: ``--topics`` (each must be in the bag), minus the bag's /clock with ``--clock``."""
    if args.topics:
        unknown = [t for t in args.topics if t not in topics]
        if unknown:
            raise BagError(f"--topics: {', '.join(unknown)} not in the bag (it has {', '.join(sorted(topics))})")
        topics = {t: topics[t] for t in args.topics}
    remapped = {old for old, _ in args.remap}
    if args.clock is not None:
        topics = {n: t for n, t in topics.items() if not (n == "/clock" and n not in remapped)}
    for old, _new in args.remap:
        if old not in topics:
            raise BagError(f"--remap {old}:=...: {old} is not a played topic of the bag")
    return topics


def _publishable(args, topics: dict[str, BagTopic]) -> dict[str, BagTopic]:
    """The topics whose recorded type is an installed ROS message (a publisher needs its type
    support; the bytes go out as recorded). Each other one is left out with one line, as
    ``ros2 bag play`` ignores a topic whose type it cannot load; none left is a BagError."""
    from ..runtime.messages import MessageTypeError, get_message

    kept = {}
    for name, t in topics.items():
        try:
            get_message(t.type_name)
        except MessageTypeError as err:
            print(f"play: {name} not played: {err}", file=sys.stderr, flush=True)
            continue
        kept[name] = t
    if topics and not kept:
        raise BagError(f"{args.bag}: no topic to play: no recorded type is an installed ROS message")
    return kept


def _check_range(args, start_ns: int, end_ns: int) -> None:
    length = (end_ns - start_ns) / _NS
    if args.start_offset > length:
        raise BagError(f"--start-offset {args.start_offset:g} is out of range: the bag lasts "
                       f"{length:.3f} s (0 to {length:.3f})")


def _start_ros(args):
    """rclpy up with the observers' transport (discovery profile, UDP on loopback), the
    lifeline and signals that stop the player; returns (rclpy, node)."""
    from ..runtime.transport import discovery_profile, loop_transport

    extra = discovery_profile()
    extra.update(loop_transport())
    os.environ.update(extra)
    import rclpy
    from rclpy.node import Node

    clear_before_init("play")
    rclpy.init(args=["play", *getattr(args, "ros_args", [])],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    lifeline.install("play", patient=True)
    return rclpy, Node("rosbag2_player", start_parameter_services=False)


def main(args: argparse.Namespace) -> int:
    """Play ``args.bag``; 0 when played to the end or stopped, 2 for a bag or option that is refused."""
    try:
        all_topics, start_ns, end_ns = bag_topics(args.bag)
        topics = _played_topics(args, all_topics)
        _check_range(args, start_ns, end_ns)
        topics = _publishable(args, topics)
    except BagError as err:
        print(f"play: {err}", file=sys.stderr, flush=True)
        return 2
    rclpy, node = _start_ros(args)
    player = Player(node, args, topics, start_ns, end_ns)
    lifeline.stops(player)
    count = sum(t.count for t in topics.values())
    keys = "; Space pauses/resumes, Right arrow steps, Up/Down change the rate" if player.keyboard.active else ""
    print(f"play: {args.bag}: {count} messages on {len(topics)} topics, {(end_ns - start_ns) / _NS:.3f} s "
          f"from bag time {start_ns / _NS:.6f}, rate {args.rate:g}"
          + (f", /clock at {args.clock:g} Hz" if args.clock else "") + keys, flush=True)
    t0 = time.monotonic()
    try:
        if args.wait_for_subscribers:
            missing = player.wait_for_subscribers(args.wait_for_subscribers)
            if missing:
                print(f"play: no subscriber on {', '.join(missing)} after {args.wait_for_subscribers:g} s; "
                      f"playing anyway", flush=True)
        player.sleep(args.delay)
        player.run()
    except BagError as err:
        print(f"\nplay: {err}", file=sys.stderr, flush=True)
        return 2
    finally:
        player.close()
    unacked = [] if player.stop else player.wait_for_acks(ACK_TIMEOUT_S)
    if unacked:
        print(f"play: {', '.join(unacked)}: not every subscriber acknowledged every message within "
              f"{ACK_TIMEOUT_S:g} s", flush=True)
    print(f"play: {player.sent} messages in {time.monotonic() - t0:.1f} s"
          + (" (stopped)" if player.stop else "") + f"; {player.lateness.text()}"
          + (f"; the bag reader was behind {player.reader_behind} times" if player.reader_behind else ""),
          flush=True)
    node.destroy_node()
    try:
        rclpy.try_shutdown()
    except Exception:
        pass
    return 0


def _standalone(argv=None) -> int:
    """``python -m dualarm_ros.bag.play BAG ...`` (the same as ``python -m dualarm_ros.bag play``)."""
    from dualarm_sim.cli import parser

    from ..runtime.arguments import split_ros_args

    ours, ros_args = split_ros_args(argv)
    ap = parser("dualarm-bag play", HELP, EXAMPLES)
    add_arguments(ap)
    args = ap.parse_args(ours)
    args.ros_args = ros_args
    return main(args)


if __name__ == "__main__":
    sys.exit(_standalone())
