"""A lean MCAP writer: the recorder's messages packed with ``struct`` into one buffer per chunk.

The file is the one the ``mcap`` library's ``Writer`` writes with the options the bag
writer used (chunked, indexes of every kind, schemas and channels repeated in the summary,
statistics, summary offsets, summary CRC, no data-section CRC), record for record
(https://mcap.dev/spec): the magic, a Header, then in the data section the Metadata
records and the Chunks, each Chunk followed by one MessageIndex per channel in it; schemas
and channels go into the chunk that is open when they are registered, as the library puts
them; then DataEnd, the summary (the Schema, Channel, Statistics, ChunkIndex, AttachmentIndex
(empty) and MetadataIndex groups, then a SummaryOffset for each group), the Footer and the
magic again.

Why not the library's Writer: it builds a ``Message`` dataclass per message and writes
each field through a ``BytesIO`` with its own ``struct.pack`` call, then one
``(log_time, offset)`` tuple per message for the index, and each index entry again field by
field when the chunk closes. Here a message costs one ``pack`` of its 31-byte record head
and appends to a ``bytearray`` and an ``array``; the per-channel counts, the time range and
the index records are computed once per chunk. The rare records (header, schema, channel,
metadata, summary) are the library's own record classes, written through its
``RecordBuilder``. ``tests/test_bag_writer.py`` checks that a recording written both ways
reads the same, record for record, with the library's readers, ``rosbags`` and ours.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)

from dualarm_sim.recordings.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
#: opcode, record length, channel id, sequence, log time, publish time: a Message record's head.
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
MESSAGE_OVERHEAD = _MESSAGE_HEAD.size  # 31 bytes before the data
_CHUNK_HEAD = struct.Struct("<BQQQQI")   # opcode, length, start, end, uncompressed size, crc
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel id, records length
_LITTLE = sys.byteorder == "little"


def _compressor(name: str):
    """``(bytes) -> bytes`` for a chunk compression name (``zstd``, ``lz4`` or ``""``)."""
    if name == "zstd":
        import zstandard

        return zstandard.ZstdCompressor().compress  # what zstandard.compress(data) does, kept
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if name == "":
        return None
    raise BagError(f"MCAP chunk compression {name!r} unknown")


class McapWriter:
    """Writes one chunked MCAP file to a binary ``stream``. One thread owns it.

    ``compression``: ``"zstd"``, ``"lz4"`` or ``""``. ``chunk_bytes``: the open chunk is
    closed (and the stream flushed) once its Message records reach this many bytes
    (``MESSAGE_OVERHEAD`` plus the data, each); :meth:`flush` closes it at any time. The interface is the subset of
    ``mcap.writer.Writer`` the bag writer uses, plus :meth:`add_messages` for a batch and
    :meth:`statistics`, which counts the open chunk too.
    """

    def __init__(self, stream, compression: str = "zstd", chunk_bytes: int = 1 << 20):
        self._stream = stream
        self._compression = compression
        self._compress = _compressor(compression)
        self.chunk_bytes = chunk_bytes
        self._rb = RecordBuilder()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        # The open chunk: its records, the bytes of schema and channel records in it, and
        # per channel the flat (log time, offset) pairs of its messages.
        self._chunk = bytearray()
        self._other_bytes = 0
        self._index: dict[int, array] = {}
        # Statistics of the closed chunks.
        self._counts: dict[int, int] = {}
        self._message_count = 0
        self._start = self._end = None
        self._chunk_count = 0
        self._finished = False

    # ------------------------------------------------------------------ rare records
    def _write_record(self, record) -> None:
        record.write(self._rb)
        self._stream.write(self._rb.end())

    def start(self, profile: str = "", library: str = "") -> None:
        self._stream.write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    def _to_chunk(self, record) -> None:
        record.write(self._rb)
        data = self._rb.end()
        self._chunk += data
        self._other_bytes += len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._to_chunk(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = channel = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                                schema_id=schema_id, metadata=metadata)
        self._to_chunk(channel)
        return cid

    def add_metadata(self, name: str, data: dict) -> None:
        """A Metadata record in the data section (with its index), after the chunks so far."""
        self._finish_chunk()
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._rb)
        record = self._rb.end()
        self._stream.write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    # ------------------------------------------------------------------ messages
    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self.add_messages(((channel_id, log_time, publish_time, sequence, data),))

    def add_messages(self, batch) -> None:
        """Append ``(channel_id, log_time, publish_time, sequence, data)`` messages (sequence
        already within uint32), closing the chunk whenever it reaches ``chunk_bytes``."""
        buf, index, pack = self._chunk, self._index, _MESSAGE_HEAD.pack
        limit = self.chunk_bytes + self._other_bytes
        for cid, log, pub, seq, data in batch:
            idx = index.get(cid)
            if idx is None:
                idx = index[cid] = array("Q")
            idx.append(log)
            idx.append(len(buf))
            buf += pack(5, 22 + len(data), cid, seq, log, pub)
            buf += data
            if len(buf) >= limit:
                self.flush()
                buf, index, limit = self._chunk, self._index, self.chunk_bytes

    def statistics(self) -> tuple[dict, int | None, int | None]:
        """(messages per channel id, first log time, last log time), the open chunk included."""
        counts = dict(self._counts)
        start, end = self._start, self._end
        for cid, idx in self._index.items():
            counts[cid] = counts.get(cid, 0) + len(idx) // 2
            times = idx[0::2]
            lo, hi = min(times), max(times)
            start = lo if start is None or lo < start else start
            end = hi if end is None or hi > end else end
        return counts, start, end

    # ------------------------------------------------------------------ chunks
    def _finish_chunk(self) -> None:
        """Write the open chunk (if it holds a message) and its message indexes."""
        index = self._index
        if not index:
            return  # schemas and channels alone wait for the next message, as the library's
        data = self._chunk
        start = end = None
        counts = self._counts
        for cid, idx in index.items():
            counts[cid] = counts.get(cid, 0) + len(idx) // 2
            times = idx[0::2]
            lo, hi = min(times), max(times)
            start = lo if start is None or lo < start else start
            end = hi if end is None or hi > end else end
        self._message_count += sum(len(idx) for idx in index.values()) // 2
        self._start = start if self._start is None or start < self._start else self._start
        self._end = end if self._end is None or end > self._end else self._end
        self._chunk_count += 1

        compressed = self._compress(data) if self._compress is not None else data
        name = self._compression.encode()
        stream = self._stream
        chunk_offset = stream.tell()
        length = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
        stream.write(_CHUNK_HEAD.pack(Opcode.CHUNK, length, start, end, len(data), zlib.crc32(data))
                     + struct.pack("<I", len(name)) + name + struct.pack("<Q", len(compressed)))
        stream.write(compressed)
        index_offset = stream.tell()
        offsets, pos = {}, index_offset
        parts = []
        for cid, idx in index.items():
            if not _LITTLE:
                idx.byteswap()
            records = idx.tobytes()
            head = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(records), cid, len(records))
            offsets[cid] = pos
            pos += len(head) + len(records)
            parts += (head, records)
        stream.write(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=1 + 8 + length, message_index_offsets=offsets, message_index_length=pos - index_offset,
            compression=self._compression, compressed_size=len(compressed), uncompressed_size=len(data)))
        self._chunk = bytearray()
        self._other_bytes = 0
        self._index = {}

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the stream (no fsync)."""
        self._finish_chunk()
        self._stream.flush()

    # ------------------------------------------------------------------ summary
    def finish(self) -> None:
        """Close the open chunk, then DataEnd, the summary, the Footer and the magic."""
        if self._finished:
            return
        self._finished = True
        self._finish_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        stream = self._stream
        summary_start = stream.tell()
        rb = RecordBuilder()
        offsets = []

        def group(opcode, records) -> None:
            begin = rb.count
            for r in records:
                r.write(rb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=rb.count - begin))

        counts = dict(self._counts)
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._message_count, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=0, metadata_count=len(self._metadata_indexes), chunk_count=self._chunk_count,
            message_start_time=0 if self._start is None else self._start,
            message_end_time=0 if self._end is None else self._end, channel_message_counts=counts)])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, ())
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start), crc)
        stream.write(summary)
        self._write_record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
        stream.write(MAGIC)
