"""Reading rosbag2 MCAP bags without ROS: the message definitions in the file, and CDR.

A rosbag2 MCAP file carries, for every topic, the ``ros2msg`` text of its type with the
types it uses appended (``MSG: pkg/Type`` sections), and every message as CDR bytes
(the 4-byte encapsulation header, then the fields in order, each primitive aligned to
its own size counted from the end of the header). That is all a reader needs: this
module parses those definitions and decodes the bytes into plain dicts, so that library
tools (:mod:`dualarm_sim.replay`) read the bags the project records, or any rosbag2 MCAP
bag of standard messages, with ``mcap`` alone and no ROS installation.

>>> defs = parse_definitions("geometry_msgs/msg/Vector3", "float64 x\\nfloat64 y\\nfloat64 z\\n")
>>> import struct
>>> decode_cdr(defs, "geometry_msgs/msg/Vector3", b"\\x00\\x01\\x00\\x00" + struct.pack("<3d", 1, 2, 3))
{'x': 1.0, 'y': 2.0, 'z': 3.0}
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

from .errors import DualarmError

#: ros2msg primitive -> (struct code, size in bytes).
PRIMITIVES = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "octet": ("B", 1),
    "int8": ("b", 1), "uint8": ("B", 1), "int16": ("h", 2), "uint16": ("H", 2),
    "int32": ("i", 4), "uint32": ("I", 4), "int64": ("q", 8), "uint64": ("Q", 8),
    "float32": ("f", 4), "float64": ("d", 8),
}
_STRINGS = ("string", "wstring")
_SEPARATOR = re.compile(r"^={10,}\s*$", re.M)
_FIELD = re.compile(r"^(?P<type>[\w/]+)(?:<=\d+)?(?P<array>\[(?P<bound><=)?(?P<n>\d*)\])?\s+(?P<name>\w+)(?P<rest>.*)$")


class BagReadError(DualarmError):
    """A bag, a message definition or a CDR message this reader cannot read."""


def _full_name(type_name: str, package: str) -> str:
    """``pkg/msg/Type`` for ``Type``, ``pkg/Type`` or ``pkg/msg/Type`` (``Header``: std_msgs)."""
    if type_name in PRIMITIVES or type_name in _STRINGS:
        return type_name
    parts = type_name.split("/")
    if len(parts) == 1:
        return "std_msgs/msg/Header" if type_name == "Header" else f"{package}/msg/{type_name}"
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return type_name


def _fields(text: str, package: str) -> list[tuple[str, str, int | None]]:
    """``[(name, type, count)]`` of one definition; count None for a scalar, -1 for a
    sequence, n for a fixed array. Constants and comments are left out."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None:
            raise BagReadError(f"message definition line {line!r} not understood")
        if m["rest"].lstrip().startswith("=") or "=" in m["name"]:
            continue  # a constant: not in the bytes
        count = None
        if m["array"]:
            count = -1 if (m["bound"] or not m["n"]) else int(m["n"])
        out.append((m["name"], _full_name(m["type"], package), count))
    return out


def parse_definitions(type_name: str, text: str) -> dict[str, list]:
    """Every type in a ``ros2msg`` schema text: ``{pkg/msg/Type: [(name, type, count)]}``."""
    type_name = _full_name(type_name, "")
    sections = _SEPARATOR.split(text)
    defs = {type_name: _fields(sections[0], type_name.split("/")[0])}
    for sec in sections[1:]:
        head, _, body = sec.strip("\n").partition("\n")
        if not head.startswith("MSG: "):
            raise BagReadError(f"schema of {type_name}: section {head!r} has no 'MSG: ' line")
        name = _full_name(head[5:].strip(), "")
        defs[name] = _fields(body, name.split("/")[0])
    return defs


class _Cdr:
    """A cursor over one CDR message (alignment counted from the end of the header)."""

    def __init__(self, data: bytes, defs: dict):
        if len(data) < 4 or data[1] not in (0, 1):
            raise BagReadError("CDR message without a valid encapsulation header")
        self.data, self.pos, self.defs = memoryview(data)[4:], 0, defs
        self.endian = "<" if data[1] == 1 else ">"

    def _align(self, n: int) -> None:
        self.pos += -self.pos % n

    def primitive(self, code: str, size: int, count: int = 1):
        self._align(size)
        vals = struct.unpack_from(f"{self.endian}{count}{code}", self.data, self.pos)
        self.pos += size * count
        return vals

    def string(self) -> str:
        (n,) = self.primitive("I", 4)
        raw = bytes(self.data[self.pos:self.pos + n])
        self.pos += n
        return raw.rstrip(b"\0").decode("utf-8", "replace")

    def value(self, type_name: str, count):
        if count is not None:
            n = self.primitive("I", 4)[0] if count < 0 else count
            if type_name in PRIMITIVES:
                return list(self.primitive(*PRIMITIVES[type_name], n)) if n else []
            return [self.value(type_name, None) for _ in range(n)]
        if type_name in PRIMITIVES:
            return self.primitive(*PRIMITIVES[type_name])[0]
        if type_name in _STRINGS:
            return self.string()
        fields = self.defs.get(type_name)
        if fields is None:
            raise BagReadError(f"type {type_name} is used but not defined in the schema")
        return {name: self.value(t, c) for name, t, c in fields}


def decode_cdr(defs: dict, type_name: str, data: bytes) -> dict:
    """The message ``data`` (CDR bytes) of type ``type_name`` as nested dicts and lists."""
    try:
        return _Cdr(data, defs).value(_full_name(type_name, ""), None)
    except struct.error as exc:
        raise BagReadError(f"{type_name}: CDR message shorter than its definition ({exc})") from None


def stamp_ns(stamp: dict) -> int:
    """A ``builtin_interfaces`` Time or Duration as integer ns."""
    return stamp["sec"] * 1_000_000_000 + stamp["nanosec"]


def mcap_files(bag) -> list[Path]:
    """The MCAP files of a bag: a directory (those its ``metadata.yaml`` lists, else every
    ``*.mcap`` in it) or one ``.mcap`` file."""
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if not bag.is_dir():
        raise BagReadError(f"bag {bag}: no such directory or file")
    meta = bag / "metadata.yaml"
    if meta.exists():
        import yaml

        info = yaml.safe_load(meta.read_text()).get("rosbag2_bagfile_information", {})
        files = [bag / p for p in info.get("relative_file_paths", [])]
    else:
        files = sorted(bag.glob("*.mcap"))
    missing = [str(p) for p in files if not p.exists()]
    if not files or missing:
        raise BagReadError(f"bag {bag}: no MCAP file" + (f" ({', '.join(missing)} missing)" if missing else ""))
    return files


def read_messages(bag, topics=None):
    """Yield ``(topic, log_ns, message dict)`` of a bag in log-time order per file; only
    ``topics`` if given. CDR messages only; a file that ends early yields what it holds."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    for path in mcap_files(bag):
        defs_by_schema = {}
        with open(path, "rb") as f:
            try:
                for schema, channel, msg in make_reader(f).iter_messages(topics=topics):
                    if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
                        continue
                    defs = defs_by_schema.get(schema.id)
                    if defs is None:
                        defs = defs_by_schema[schema.id] = parse_definitions(schema.name, schema.data.decode())
                    yield channel.topic, msg.log_time, decode_cdr(defs, schema.name, msg.data)
            except (McapError, struct.error, EOFError) as exc:
                raise BagReadError(f"bag file {path}: {exc} (python -m dualarm_ros.record --repair fixes "
                                   "a bag whose recorder was killed)") from None
