"""What ``bag play`` plays: the QoS of a topic's publisher, and the bag's messages read in a
process of their own.

The topics (type, offered QoS profiles, count) and the time range come from the MCAP
summaries (:func:`dualarm_sim.recordings.reader.bag_topics`), so any rosbag2 MCAP bag
plays, with or without ``metadata.yaml``; :func:`offered_qos` turns a topic's recorded
offers into the QoS of its publisher. :class:`ReaderProcess` reads the MCAP chunks
(:func:`dualarm_sim.recordings.reader.raw_messages`) in a child process and hands the
messages over a pipe: decoding a chunk holds the GIL for 0.1-0.5 s at a time (measured on a
10 s sim-clock bag: 1 % of messages took more than 0.9 ms to come out of the MCAP reader),
which in a thread of the player made messages leave up to 100 ms late. A bag that turns
out damaged while it plays stops the child with one line, which the player reports.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import struct
import subprocess
import sys
import threading
from pathlib import Path

from dualarm_sim.recordings.errors import BagError
from dualarm_sim.recordings.reader import raw_messages

#: The depth a keep-all publisher asks for (a resource hint): 1 s of a 1 kHz stream, the
#: observers' depth (``runtime/topics.OBSERVER_DEPTH``).
UNKNOWN_DEPTH = 1000
#: A message on the pipe: log time (ns), topic index, length of the CDR bytes that follow.
_HEADER = struct.Struct("<qII")
#: The topic index of the record that ends a pass over the bag.
END_OF_PASS = 0xFFFFFFFF
#: The pipe's buffer (Linux F_SETPIPE_SZ), and the size of the blocks read from it.
PIPE_BYTES = 1 << 20
#: How far the reader may get ahead of the player, in bytes held in memory (about 20 s of
#: a sim-clock bag of this project: 3 MB of CDR a second).
AHEAD_BYTES = 64 << 20
#: Blocks in memory before the first message is sent.
PRIME_BLOCKS = 4


def offered_qos(offers: list[dict], count: int):
    """The QoS to publish a topic with, adapted to its recorded publishers' offers as rosbag2
    does: reliable only if every offer is, transient local only if every offer is.

    rmw reports no history or depth of a remote publisher ("unknown", depth 0), so a bag
    recorded from a live graph never says. Such a volatile topic is published keep-all:
    a reliable reader then gets every message however late it matched (a keep-last writer
    was seen to start a late-matched reader past its first samples,
    ``runtime/topics.MATCH_SETTLE_S``) and a full keep-all reader is waited for, not
    skipped. A transient-local one is kept as deep as its ``count`` of messages, so a late
    subscriber gets every one, as recorded.

    >>> q = offered_qos([{"history": "unknown", "depth": 0, "reliability": "reliable",
    ...                   "durability": "transient_local"}], 96)
    >>> q.history.name, q.depth, q.reliability.name, q.durability.name
    ('KEEP_LAST', 96, 'RELIABLE', 'TRANSIENT_LOCAL')
    >>> offered_qos([{"history": "unknown", "reliability": "reliable"}], 5).history.name
    'KEEP_ALL'
    >>> q = offered_qos([{"history": "keep_last", "depth": 7, "reliability": "best_effort"},
    ...                  {"history": "keep_last", "depth": 3, "reliability": "reliable"}], 5)
    >>> q.history.name, q.depth, q.reliability.name
    ('KEEP_LAST', 7, 'BEST_EFFORT')
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    offers = offers or [{}]
    reliable = all(o.get("reliability", "reliable") == "reliable" for o in offers)
    latched = all(o.get("durability") == "transient_local" for o in offers)
    histories = {o.get("history", "unknown") for o in offers}
    if histories == {"keep_last"}:
        history, depth = HistoryPolicy.KEEP_LAST, max(int(o.get("depth") or 1) for o in offers)
    elif latched and histories != {"keep_all"}:
        history, depth = HistoryPolicy.KEEP_LAST, max(1, count)
    else:
        history, depth = HistoryPolicy.KEEP_ALL, UNKNOWN_DEPTH
    return QoSProfile(history=history, depth=max(1, depth),
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class ReaderProcess:
    """The bag's messages, decoded by a child process (``python -c``) and read from its stdout.

    The child reads the played range once, or over and over with ``loop``, each pass
    followed by an end-of-pass record; it dies with the player (parent-death signal, or
    the pipe closing) and ignores SIGINT (the player's Ctrl-C ends it).
    """

    def __init__(self, bag: Path, topics: list[str], start_ns: int, loop: bool):
        from ..runtime.process import die_with_parent

        self.topics = list(topics)
        spec = json.dumps({"bag": str(bag), "topics": self.topics, "start_ns": start_ns, "loop": loop})
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from dualarm_ros.bag.play_source import reader_main; reader_main()", spec],
            stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, preexec_fn=die_with_parent,
            bufsize=0)
        _grow_pipe(self.proc.stdout.fileno())
        # A pump thread moves the pipe into memory (os.read releases the GIL; it holds it only
        # to queue a block), so the child can run :data:`AHEAD_BYTES` ahead, not only a pipe's worth.
        self.blocks: queue.Queue = queue.Queue(AHEAD_BYTES // PIPE_BYTES)
        self.buf, self.pos, self.error = b"", 0, b""
        self.pump = threading.Thread(target=self._pump, name="bag-pipe", daemon=True)
        self.pump.start()

    def _pump(self) -> None:
        fd = self.proc.stdout.fileno()
        while True:
            try:
                block = os.read(fd, PIPE_BYTES)
            except OSError:
                block = b""
            self.blocks.put(block)
            if not block:
                return

    def _read(self, n: int) -> bytes:
        """``n`` bytes from the pumped blocks (fewer only at the end)."""
        while len(self.buf) - self.pos < n:
            block = self.blocks.get()
            if not block:
                self.blocks.put(block)  # the end stays the end
                break
            self.buf, self.pos = self.buf[self.pos:] + block, 0
        out = self.buf[self.pos:self.pos + n]
        self.pos += len(out)
        return out

    def get(self):
        """The next ``(log_ns, topic index, data)``; ``(0, END_OF_PASS, b"")`` after each
        pass; None at the end (the child gone)."""
        head = self._read(_HEADER.size)
        if len(head) < _HEADER.size:
            self.close()
            if self.proc.returncode not in (0, None, -signal.SIGTERM):
                why = self.error.decode(errors="replace").strip().splitlines()
                raise BagError(why[-1] if why else f"reading the bag failed (reader exit code {self.proc.returncode})")
            return None
        log_ns, index, size = _HEADER.unpack(head)
        return log_ns, index, (self._read(size) if size else b"")

    def prime(self, stopped, timeout: float = 30.0) -> None:
        """Wait until :data:`PRIME_BLOCKS` blocks are in memory, the child has read
        everything, or ``stopped()``: the first chunks are decoded before the first message is due."""
        import time

        end = time.monotonic() + timeout
        while not stopped() and self.proc.poll() is None and time.monotonic() < end:
            if self.blocks.qsize() >= PRIME_BLOCKS:
                return
            time.sleep(0.01)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        if not self.proc.stderr.closed:
            self.error = self.proc.stderr.read()
            self.proc.stderr.close()
        while self.blocks.qsize():      # unblock a pump waiting on a full queue
            self.blocks.get_nowait()


def _grow_pipe(fd: int) -> None:
    try:
        import fcntl

        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
    except OSError:
        pass    # the default 64 KiB is enough ahead at this project's rates, just less slack


def reader_main() -> None:
    """The child of :class:`ReaderProcess`: the spec (JSON) in ``argv[1]``, records on stdout."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    spec = json.loads(sys.argv[1])
    bag, topics, start_ns = Path(spec["bag"]), spec["topics"], spec["start_ns"]
    index = {t: i for i, t in enumerate(topics)}
    _grow_pipe(sys.stdout.fileno())
    out = open(sys.stdout.fileno(), "wb", buffering=PIPE_BYTES, closefd=False)  # whole blocks into the pipe
    pack = _HEADER.pack
    try:
        while True:
            for topic, _type, log_ns, _pub, _seq, data in raw_messages(bag, topics):
                if log_ns >= start_ns:
                    out.write(pack(log_ns, index[topic], len(data)))
                    out.write(data)
            out.write(pack(0, END_OF_PASS, 0))
            out.flush()
            if not spec["loop"]:
                return
    except BrokenPipeError:     # the player is gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), out.fileno())
    except BagError as err:     # a damaged chunk: one line for the player to report
        out.flush()
        print(err, file=sys.stderr, flush=True)
        sys.exit(2)
