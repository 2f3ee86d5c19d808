"""MCAP's records (https://mcap.dev/spec): opcodes and layouts, each record type as a tuple,
fields read from bytes with every length checked (:class:`Cursor`), and a chunk's body
decompressed into at most the size it declares (:func:`decompress`).

A record is opcode u8, length u64, body. Nothing here reads a file: :mod:`.container` hands
it bytes already read, and a field that runs past its record or buffer raises
:class:`ShortRecord`, which the container turns into a one-line error naming the file and
the byte offset.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

(OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX,
 OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET,
 OP_DATA_END) = range(1, 16)
#: The footer record: opcode, length, summary start, summary offset start, summary CRC.
FOOTER = struct.Struct("<BQQQI")
MESSAGE = struct.Struct("<HIQQ")
CHUNK = struct.Struct("<QQQI")
CHUNK_INDEX = struct.Struct("<QQQQ")
STATISTICS = struct.Struct("<QHIIIIQQ")
TWO_Q = struct.Struct("<QQ")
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


class ShortRecord(Exception):
    """A field runs past the end of its record or buffer."""


class Cursor:
    """Little-endian fields of a byte buffer between ``pos`` and ``end``, each checked."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf, pos: int = 0, end: int | None = None):
        self.buf, self.pos, self.end = buf, pos, len(buf) if end is None else end

    def take(self, n: int) -> bytes:
        if n > self.end - self.pos:
            raise ShortRecord
        b = self.buf[self.pos:self.pos + n]
        self.pos += n
        return bytes(b)

    def unpack(self, fmt: struct.Struct):
        if fmt.size > self.end - self.pos:
            raise ShortRecord
        v = fmt.unpack_from(self.buf, self.pos)
        self.pos += fmt.size
        return v

    def int(self, code: str) -> int:
        return self.unpack(_INTS[code])[0]

    def string(self) -> str:
        return self.take(self.int("I")).decode("utf-8")

    def string_map(self) -> dict:
        n = self.int("I")
        sub = Cursor(self.buf, self.pos, self.pos + n)
        if sub.end > self.end:
            raise ShortRecord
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
            raise ShortRecord
        out = dict(struct.iter_unpack("<HQ", self.buf[self.pos:self.pos + n]))
        self.pos += n
        return out


_INTS = {c: struct.Struct("<" + c) for c in "BHIQ"}


def records(buf, pos: int = 0, end: int | None = None):
    """``(opcode, body start, body end)`` of each record in ``buf[pos:end]``."""
    end = len(buf) if end is None else end
    while pos < end:
        if end - pos < 9:
            raise ShortRecord
        op, length = buf[pos], int.from_bytes(buf[pos + 1:pos + 9], "little")
        start = pos + 9
        if length > end - start:
            raise ShortRecord
        yield op, start, start + length
        pos = start + length


def parse_schema(c: Cursor) -> Schema:
    return Schema(c.int("H"), c.string(), c.string(), c.take(c.int("I")))


def parse_channel(c: Cursor) -> Channel:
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


def parse_record(op: int, body: bytes):
    """``(kind, record)`` of a schema, channel, message or metadata record; None for the others."""
    c = Cursor(body)
    if op == OP_SCHEMA:
        return "schema", parse_schema(c)
    if op == OP_CHANNEL:
        return "channel", parse_channel(c)
    if op == OP_MESSAGE:
        cid, seq, log, pub = c.unpack(MESSAGE)
        return "message", Message(cid, seq, log, pub, body[MESSAGE.size:])
    if op == OP_METADATA:
        return "metadata", Metadata(c.string(), c.string_map())
    return None
