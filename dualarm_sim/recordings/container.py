"""The MCAP container, read without trusting it: summary, chunks and records, bounded by the file.

An MCAP file (https://mcap.dev/spec) is the magic, then records (opcode u8, length u64,
body), a summary section (schemas, channels, chunk indexes, statistics, metadata
indexes) and a footer that points at it, then the magic again. This reader parses the
records itself, from bytes already read, and checks every length against what is left
before it reads or allocates anything, so no field of a crafted file can make it read
past the file, allocate more than the file holds, or loop longer than the file is long:

- a chunk is read whole (it lies inside the file) and decompressed into at most the size
  it declares, which may be at most :data:`MAX_RATIO` times its compressed size plus
  :data:`SLACK` bytes (the project's bags compress about 5 to 1); it must decompress to
  exactly that size and match its CRC (when it has one);
- the messages come out in log-time order (chunk by chunk, merged on a heap the way the
  ``mcap`` library's reader orders them: log time, then chunk offset, then position);
- a file whose end is not a footer and the magic (a recording that was killed, a copy
  cut short) is :class:`~.errors.IncompleteBag`, which names ``record --repair``; any other
  inconsistency is :class:`~.errors.CorruptBag`, naming the file and the byte offset.

:func:`verify` reads every record of the file, every chunk and every CRC (``bag info
--verify``); :func:`salvage` reads the complete records of a file cut short (``record
--repair``).
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from typing import NamedTuple

from dualarm_sim.recordings.errors import CorruptBag, NotABag, incomplete
from dualarm_sim.recordings.paths import MAGIC

(OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX,
 OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET,
 OP_DATA_END) = range(1, 16)
#: The footer record (opcode, length, summary start, summary offset start, summary CRC) and the magic.
_FOOTER = struct.Struct("<BQQQI")
_TAIL = _FOOTER.size + len(MAGIC)
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQI")
#: A chunk may declare at most this many times its compressed size, plus :data:`SLACK`.
MAX_RATIO = 100
SLACK = 4096


class Schema(NamedTuple):
    id: int
    name: str
    encoding: str
    data: bytes


class Channel(NamedTuple):
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


class Message(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class Metadata(NamedTuple):
    name: str
    metadata: dict


class ChunkIndex(NamedTuple):
    message_start_time: int
    chunk_start_offset: int
    chunk_length: int
    channels: frozenset   # the channel ids it holds messages of (empty: unknown)


class Statistics(NamedTuple):
    message_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict


class Summary(NamedTuple):
    schemas: dict
    channels: dict
    chunk_indexes: list
    statistics: Statistics | None
    metadata_offsets: list     # (offset, name) of each metadata record


class _Short(Exception):
    """A field runs past the end of its record or buffer."""


class _Cursor:
    """Little-endian fields of a byte buffer between ``pos`` and ``end``, each checked."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf, pos: int = 0, end: int | None = None):
        self.buf, self.pos, self.end = buf, pos, len(buf) if end is None else end

    def take(self, n: int) -> bytes:
        if n > self.end - self.pos:
            raise _Short
        b = self.buf[self.pos:self.pos + n]
        self.pos += n
        return bytes(b)

    def unpack(self, fmt: struct.Struct):
        if fmt.size > self.end - self.pos:
            raise _Short
        v = fmt.unpack_from(self.buf, self.pos)
        self.pos += fmt.size
        return v

    def int(self, code: str) -> int:
        return self.unpack(_INTS[code])[0]

    def string(self) -> str:
        return self.take(self.int("I")).decode("utf-8")

    def string_map(self) -> dict:
        n = self.int("I")
        sub = _Cursor(self.buf, self.pos, self.pos + n)
        if sub.end > self.end:
            raise _Short
        out = {}
        while sub.pos < sub.end:
            key = sub.string()
            out[key] = sub.string()
        self.pos = sub.end
        return out

    def id_map(self) -> dict:
        """A map of u16 keys to u64 values (message index offsets, channel counts)."""
        n = self.int("I")
        if n % 10 or n > self.end - self.pos:
            raise _Short
        out = dict(struct.iter_unpack("<HQ", self.buf[self.pos:self.pos + n]))
        self.pos += n
        return out


_INTS = {c: struct.Struct("<" + c) for c in "BHIQ"}


def records(buf, pos: int = 0, end: int | None = None):
    """``(opcode, body start, body end)`` of each record in ``buf[pos:end]``."""
    end = len(buf) if end is None else end
    while pos < end:
        if end - pos < 9:
            raise _Short
        op, length = buf[pos], int.from_bytes(buf[pos + 1:pos + 9], "little")
        start = pos + 9
        if length > end - start:
            raise _Short
        yield op, start, start + length
        pos = start + length


def _schema(c: _Cursor) -> Schema:
    return Schema(c.int("H"), c.string(), c.string(), c.take(c.int("I")))


def _channel(c: _Cursor) -> Channel:
    return Channel(c.int("H"), c.int("H"), c.string(), c.string(), c.string_map())


def decompress(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's records: ``data`` decompressed into at most ``size`` bytes (ValueError if it
    does not give exactly ``size``, or ``size`` exceeds the :data:`MAX_RATIO` bound)."""
    if size > MAX_RATIO * len(data) + SLACK:
        raise ValueError(f"declares {size} bytes uncompressed from {len(data)}, more than {MAX_RATIO} to 1: refused")
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        reader = zstandard.ZstdDecompressor().stream_reader(data)
        parts, n = [], 0
        while n <= size:
            part = reader.read(size + 1 - n)
            if not part:
                break
            parts.append(part)
            n += len(part)
        out = b"".join(parts)
    elif compression == "lz4":
        import lz4.frame

        d = lz4.frame.LZ4FrameDecompressor()
        out = d.decompress(data, max_length=size + 1)
        if not d.eof:
            raise ValueError("its lz4 frame is cut short or longer than it declares")
    else:
        raise ValueError(f"compression {compression!r} unknown (zstd, lz4 or none are read)")
    if len(out) != size:
        raise ValueError(f"decompresses to {len(out)}{'+' if len(out) > size else ''} bytes, not the {size} it declares")
    return out


class McapFile:
    """One MCAP file with its summary, opened for reading; :meth:`messages` in log-time order.

    Raises
    ------
    NotABag
        Not an MCAP file.
    IncompleteBag
        No footer, no summary or no statistics (a recording that was killed).
    CorruptBag
        A summary that does not parse or points outside the file.
    """

    def __init__(self, path, bag_dir=None, summary: bool = True):
        self.path = path
        self.bag_dir = bag_dir if bag_dir is not None else path
        try:
            self.f = open(path, "rb")
        except OSError as err:
            raise NotABag(f"cannot read {path}: {err.strerror or err}") from None
        try:
            self.size = os.fstat(self.f.fileno()).st_size
            if self.f.read(len(MAGIC)) != MAGIC:
                raise NotABag(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
            self.summary = self._read_summary() if summary else None
        except BaseException:
            self.f.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self.f.close()

    def corrupt(self, what: str) -> CorruptBag:
        return CorruptBag(f"{self.path}: {what}")

    def _read(self, offset: int, n: int) -> bytes:
        if offset < 0 or n < 0 or offset + n > self.size:
            raise self.corrupt(f"a record at byte {offset} runs past the end of the file ({self.size} bytes)")
        self.f.seek(offset)
        return self.f.read(n)

    def footer(self) -> tuple[int, int, int, int]:
        """(footer offset, summary start, summary offset start, summary CRC); IncompleteBag without one."""
        if self.size < len(MAGIC) + _TAIL:
            raise incomplete(self.path, self.bag_dir)
        at = self.size - _TAIL
        tail = self._read(at, _TAIL)
        op, length, start, offsets, crc = _FOOTER.unpack_from(tail)
        if tail[-len(MAGIC):] != MAGIC or op != OP_FOOTER or length != _FOOTER.size - 9:
            raise incomplete(self.path, self.bag_dir)
        return at, start, offsets, crc

    def _read_summary(self) -> Summary:
        at, start, _offsets, _crc = self.footer()
        if start == 0:
            raise incomplete(self.path, self.bag_dir)
        if not len(MAGIC) <= start <= at:
            raise self.corrupt(f"its footer puts the summary at byte {start}, outside the file")
        buf = self._read(start, at - start)
        schemas, channels, chunks, stats, meta = {}, {}, [], None, []
        try:
            for op, a, b in records(buf):
                c = _Cursor(buf, a, b)
                if op == OP_SCHEMA:
                    s = _schema(c)
                    schemas[s.id] = s
                elif op == OP_CHANNEL:
                    ch = _channel(c)
                    channels[ch.id] = ch
                elif op == OP_CHUNK_INDEX:
                    t0, _t1, offset, length = c.unpack(_CHUNK_INDEX)
                    if not len(MAGIC) <= offset <= start or length > start - offset:
                        raise self.corrupt(f"a chunk index points at bytes {offset}..{offset + length}, outside the "
                                           "data section")
                    chunks.append(ChunkIndex(t0, offset, length, frozenset(c.id_map())))
                elif op == OP_STATISTICS:
                    count, *_counts, t0, t1 = c.unpack(_STATISTICS)
                    stats = Statistics(count, t0, t1, c.id_map())
                elif op == OP_METADATA_INDEX:
                    offset, _length = c.unpack(_TWO_Q)
                    meta.append((offset, c.string()))
        except (_Short, UnicodeDecodeError):
            raise self.corrupt(f"its summary section (from byte {start}) does not parse") from None
        if stats is None:
            raise incomplete(self.path, self.bag_dir)
        return Summary(schemas, channels, chunks, stats, meta)

    # ------------------------------------------------------------------ chunks
    def chunk_records(self, offset: int, length: int) -> bytes:
        """The records of the chunk at ``offset`` (its record of ``length`` bytes), decompressed and checked."""
        raw = self._read(offset, length)
        try:
            op, body, end = next(records(raw))
            if op != OP_CHUNK or end != len(raw):
                raise _Short
            c = _Cursor(raw, body, end)
            _t0, _t1, size, crc = c.unpack(_CHUNK)
            compression = c.string()
            data = c.take(c.int("Q"))
        except (_Short, StopIteration, UnicodeDecodeError):
            raise self.corrupt(f"the chunk at byte {offset} is not a chunk record") from None
        try:
            out = decompress(compression, data, size)
        except Exception as err:  # the decompressors' own errors (zstd.ZstdError, lz4's RuntimeError) too
            raise self.corrupt(f"the chunk at byte {offset} ({compression or 'uncompressed'}) {err}") from None
        if crc and zlib.crc32(out) != crc:
            raise self.corrupt(f"the chunk at byte {offset} fails its CRC (a damaged copy)")
        return out

    def chunk_messages(self, offset: int, length: int, wanted=None):
        """``(position, Message)`` of the chunk at ``offset``: those of channels in ``wanted`` (all if None)."""
        buf = self.chunk_records(offset, length)
        out = []
        try:
            for i, (op, a, b) in enumerate(records(buf)):
                if op == OP_MESSAGE:
                    if b - a < _MESSAGE.size:
                        raise _Short
                    cid, seq, log, pub = _MESSAGE.unpack_from(buf, a)
                    if wanted is None or cid in wanted:
                        out.append((i, Message(cid, seq, log, pub, buf[a + _MESSAGE.size:b])))
        except (_Short, struct.error):
            raise self.corrupt(f"a record of the chunk at byte {offset} runs past the chunk's end") from None
        return out

    def messages(self, topics=None):
        """Yield every ``(Channel, Message)`` (only ``topics`` if given) in log-time order."""
        channels = self.summary.channels
        wanted = None if topics is None else {cid for cid, ch in channels.items() if ch.topic in set(topics)}
        if not self.summary.chunk_indexes:
            yield from self._unchunked(wanted)
            return
        heap = [(ci.message_start_time, ci.chunk_start_offset, -1, ci) for ci in self.summary.chunk_indexes
                if wanted is None or not ci.channels or wanted & ci.channels]
        heapq.heapify(heap)
        while heap:
            _t, offset, index, item = heapq.heappop(heap)
            if index >= 0:
                yield item
                continue
            for i, msg in self.chunk_messages(offset, item.chunk_length, wanted):
                ch = channels.get(msg.channel_id)
                if ch is None:
                    raise self.corrupt(f"a message in the chunk at byte {offset} is on channel {msg.channel_id}, "
                                       "which the summary does not define")
                heapq.heappush(heap, (msg.log_time, offset, i, (ch, msg)))

    def _unchunked(self, wanted):
        """Messages written outside chunks (allowed by MCAP), sorted by log time."""
        found = [(m.log_time, pos, m) for pos, (kind, m) in enumerate(self.scan())
                 if kind == "message" and (wanted is None or m.channel_id in wanted)]
        for _log, _pos, m in sorted(found, key=lambda x: x[:2]):
            ch = self.summary.channels.get(m.channel_id)
            if ch is None:
                raise self.corrupt(f"a message is on channel {m.channel_id}, which the summary does not define")
            yield ch, m

    # ------------------------------------------------------------- linear reading
    def scan(self, stop_at_error: bool = False):
        """Yield ``(kind, record)`` of every schema, channel, message and metadata record of the
        data section in file order, chunks opened; ``("error", text)`` last if ``stop_at_error``
        and a record is cut short or damaged (else the error is raised)."""
        pos, end = len(MAGIC), self.size
        while pos < end:
            try:
                head = self._read(pos, 9)
                op, length = head[0], int.from_bytes(head[1:], "little")
                if op == OP_FOOTER:
                    return
                body = self._read(pos + 9, length)
                if op == OP_CHUNK:
                    for kind, rec in self._chunk_scan(pos, length + 9):
                        yield kind, rec
                else:
                    rec = _record(op, body)
                    if rec is not None:
                        yield rec
            except (CorruptBag, _Short, UnicodeDecodeError, struct.error) as err:
                if not stop_at_error:
                    raise err if isinstance(err, CorruptBag) else self.corrupt(f"the record at byte {pos} does not parse")
                yield "error", (str(err) if isinstance(err, CorruptBag) else f"the record at byte {pos} does not parse")
                return
            pos += 9 + length

    def _chunk_scan(self, offset: int, length: int):
        buf = self.chunk_records(offset, length)
        out = []
        try:
            for op, a, b in records(buf):
                rec = _record(op, buf[a:b])
                if rec is not None:
                    out.append(rec)
        except (_Short, UnicodeDecodeError, struct.error):
            raise self.corrupt(f"a record of the chunk at byte {offset} does not parse") from None
        return out

    def metadata(self, name: str) -> dict | None:
        """The map of the metadata record ``name`` (e.g. ``rosbag2``), by the summary's index."""
        for offset, found in self.summary.metadata_offsets:
            if found != name:
                continue
            head = self._read(offset, 9)
            body = self._read(offset + 9, int.from_bytes(head[1:], "little"))
            try:
                rec = _record(head[0], body)
            except (_Short, UnicodeDecodeError, struct.error):
                rec = None
            if rec is None or rec[0] != "metadata":
                raise self.corrupt(f"the metadata index points at byte {offset}, where there is no metadata record")
            return rec[1].metadata
        return None


_CHUNK_INDEX = struct.Struct("<QQQQ")
_STATISTICS = struct.Struct("<QHIIIIQQ")
_TWO_Q = struct.Struct("<QQ")


def _record(op: int, body: bytes):
    """``(kind, record)`` of a schema, channel, message or metadata record; None for the others."""
    c = _Cursor(body)
    if op == OP_SCHEMA:
        return "schema", _schema(c)
    if op == OP_CHANNEL:
        return "channel", _channel(c)
    if op == OP_MESSAGE:
        cid, seq, log, pub = c.unpack(_MESSAGE)
        return "message", Message(cid, seq, log, pub, body[_MESSAGE.size:])
    if op == OP_METADATA:
        return "metadata", Metadata(c.string(), c.string_map())
    return None


def salvage(path):
    """Every complete record of a (possibly truncated) MCAP file, in file order: ``(schemas by
    id, channels by id, messages, the rosbag2 metadata map or None, why reading stopped or None)``.
    A record cut short or a chunk failing its CRC ends it: at most the open chunk is lost."""
    schemas, channels, messages, meta, error = {}, {}, [], None, None
    with McapFile(path, summary=False) as f:
        for kind, rec in f.scan(stop_at_error=True):
            if kind == "schema":
                schemas[rec.id] = rec
            elif kind == "channel":
                channels[rec.id] = rec
            elif kind == "message":
                messages.append(rec)
            elif kind == "metadata" and rec.name == "rosbag2":
                meta = rec.metadata
            elif kind == "error":
                error = rec
    return schemas, channels, messages, meta, error


def has_summary(path) -> bool:
    """Whether ``path`` is an MCAP file that ends with a readable summary and statistics."""
    try:
        with McapFile(path):
            return True
    except Exception:
        return False


def verify(path) -> dict:
    """Read every record of ``path``, decompress every chunk and check every CRC (chunks, the
    data section, the summary) and the message counts against the statistics.

    Returns ``{"chunks": n, "messages": n, "bytes": size}``; CorruptBag (or IncompleteBag) otherwise.
    """
    with McapFile(path) as f:
        at, start, offsets, summary_crc = f.footer()
        counts: dict = {}
        chunks = 0
        pos = len(MAGIC)
        data_crc = zlib.crc32(MAGIC)
        while pos < start:
            head = f._read(pos, 9)
            op, length = head[0], int.from_bytes(head[1:], "little")
            body = f._read(pos + 9, length)
            if op == OP_DATA_END:
                expected = int.from_bytes(body[:4], "little") if length >= 4 else 0
                if expected and expected != data_crc:
                    raise f.corrupt("its data section fails its CRC (a damaged copy)")
            data_crc = zlib.crc32(body, zlib.crc32(head, data_crc))
            if op == OP_CHUNK:
                chunks += 1
                for _i, m in f.chunk_messages(pos, length + 9):
                    counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
            elif op == OP_MESSAGE:
                cid = int.from_bytes(body[:2], "little")
                counts[cid] = counts.get(cid, 0) + 1
            pos += 9 + length
        tail = f._read(start, at + _FOOTER.size - 4 - start)
        if summary_crc and zlib.crc32(tail) != summary_crc:
            raise f.corrupt("its summary section fails its CRC (a damaged copy)")
        stats = f.summary.statistics
        total = sum(counts.values())
        if total != stats.message_count or any(counts.get(c, 0) != n for c, n in stats.channel_message_counts.items()):
            raise f.corrupt(f"it holds {total} messages, its statistics say {stats.message_count}")
        return {"chunks": chunks, "messages": total, "bytes": f.size}
