"""The MCAP container, read without trusting it: summary, chunks and records, bounded by the file.

An MCAP file (https://mcap.dev/spec) is the magic, then records (opcode u8, length u64,
body), a summary section (schemas, channels, chunk indexes, statistics, metadata
indexes) and a footer that points at it, then the magic again. This reader parses the
records itself, from bytes already read, and checks every length against what is left
before it reads or allocates anything, so no field of a crafted file can make it read
past the file, allocate more than the file holds, or loop longer than the file is long:

- a chunk is read whole (it lies inside the file) and decompressed into at most the size
  it declares, which may be at most :data:`~.records.MAX_RATIO` times its compressed size plus
  :data:`~.records.SLACK` bytes (the project's bags compress about 5 to 1); it must decompress to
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

from dualarm_sim.recordings.errors import CorruptBag, NotABag, incomplete
from dualarm_sim.recordings.paths import MAGIC
from dualarm_sim.recordings.records import (CHUNK, CHUNK_INDEX, FOOTER, MESSAGE, OP_CHANNEL, OP_CHUNK,
                                            OP_CHUNK_INDEX, OP_DATA_END, OP_FOOTER, OP_MESSAGE, OP_METADATA_INDEX,
                                            OP_SCHEMA, OP_STATISTICS, STATISTICS, TWO_Q, ChunkIndex, Cursor,
                                            Message, ShortRecord, Statistics, Summary, decompress, parse_channel,
                                            parse_record, parse_schema, records)

#: The footer record and the magic after it.
_TAIL = FOOTER.size + len(MAGIC)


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
        op, length, start, offsets, crc = FOOTER.unpack_from(tail)
        if tail[-len(MAGIC):] != MAGIC or op != OP_FOOTER or length != FOOTER.size - 9:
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
                c = Cursor(buf, a, b)
                if op == OP_SCHEMA:
                    s = parse_schema(c)
                    schemas[s.id] = s
                elif op == OP_CHANNEL:
                    ch = parse_channel(c)
                    channels[ch.id] = ch
                elif op == OP_CHUNK_INDEX:
                    t0, _t1, offset, length = c.unpack(CHUNK_INDEX)
                    if not len(MAGIC) <= offset <= start or length > start - offset:
                        raise self.corrupt(f"a chunk index points at bytes {offset}..{offset + length}, outside the "
                                           "data section")
                    chunks.append(ChunkIndex(t0, offset, length, frozenset(c.id_map())))
                elif op == OP_STATISTICS:
                    count, *_counts, t0, t1 = c.unpack(STATISTICS)
                    stats = Statistics(count, t0, t1, c.id_map())
                elif op == OP_METADATA_INDEX:
                    offset, _length = c.unpack(TWO_Q)
                    meta.append((offset, c.string()))
        except (ShortRecord, UnicodeDecodeError):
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
                raise ShortRecord
            c = Cursor(raw, body, end)
            _t0, _t1, size, crc = c.unpack(CHUNK)
            compression = c.string()
            data = c.take(c.int("Q"))
        except (ShortRecord, StopIteration, UnicodeDecodeError):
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
                    if b - a < MESSAGE.size:
                        raise ShortRecord
                    cid, seq, log, pub = MESSAGE.unpack_from(buf, a)
                    if wanted is None or cid in wanted:
                        out.append((i, Message(cid, seq, log, pub, buf[a + MESSAGE.size:b])))
        except (ShortRecord, struct.error):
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
                    rec = parse_record(op, body)
                    if rec is not None:
                        yield rec
            except (CorruptBag, ShortRecord, UnicodeDecodeError, struct.error) as err:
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
                rec = parse_record(op, buf[a:b])
                if rec is not None:
                    out.append(rec)
        except (ShortRecord, UnicodeDecodeError, struct.error):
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
                rec = parse_record(head[0], body)
            except (ShortRecord, UnicodeDecodeError, struct.error):
                rec = None
            if rec is None or rec[0] != "metadata":
                raise self.corrupt(f"the metadata index points at byte {offset}, where there is no metadata record")
            return rec[1].metadata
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
        tail = f._read(start, at + FOOTER.size - 4 - start)
        if summary_crc and zlib.crc32(tail) != summary_crc:
            raise f.corrupt("its summary section fails its CRC (a damaged copy)")
        stats = f.summary.statistics
        total = sum(counts.values())
        if total != stats.message_count or any(counts.get(c, 0) != n for c, n in stats.channel_message_counts.items()):
            raise f.corrupt(f"it holds {total} messages, its statistics say {stats.message_count}")
        return {"chunks": chunks, "messages": total, "bytes": f.size}
