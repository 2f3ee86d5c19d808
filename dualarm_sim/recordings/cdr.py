"""Message definitions (``ros2msg``) and CDR, decoded without ROS and without trusting the file.

A rosbag2 MCAP file carries, for every topic, the ``ros2msg`` text of its type with the
types it uses appended (``MSG: pkg/Type`` sections, after a line of ``=``), and every
message as CDR bytes (the 4-byte encapsulation header, then the fields in order, each
primitive aligned to its own size counted from the end of the header). This module parses
those definitions and decodes the bytes into plain dicts and lists.

What a crafted schema or message could do, and what stops it:

- a type that contains itself (directly or through others), or types nested deeper than
  :data:`MAX_DEPTH`: refused when the schema is parsed (ROS has no recursive types);
- a type that is used but not defined, a fixed array of size 0: refused when parsed;
- a sequence length of 2^32 of a type without fields: a type without fields is one byte in
  CDR (rosidl gives it the member ``structure_needs_at_least_one_member``), and every count
  is checked against the bytes left before anything is decoded, so a message makes at most
  about :data:`MAX_DEPTH` steps of work per byte it holds;
- a message shorter than its definition says: refused, naming the type.

>>> defs = parse_definitions("geometry_msgs/msg/Vector3", "float64 x\\nfloat64 y\\nfloat64 z\\n")
>>> import struct
>>> decode_cdr(defs, "geometry_msgs/msg/Vector3", b"\\x00\\x01\\x00\\x00" + struct.pack("<3d", 1, 2, 3))
{'x': 1.0, 'y': 2.0, 'z': 3.0}
>>> parse_definitions("a/msg/A", "a/B b\\n" + "=" * 80 + "\\nMSG: a/B\\nA a\\n")
Traceback (most recent call last):
...
dualarm_sim.recordings.errors.BadSchema: schema of a/msg/A: type a/msg/A contains itself (a/msg/A -> a/msg/B -> a/msg/A)
"""

from __future__ import annotations

import re
import struct

from dualarm_sim.recordings.errors import BadSchema

#: ros2msg primitive -> (struct code, size in bytes).
PRIMITIVES = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "octet": ("B", 1),
    "int8": ("b", 1), "uint8": ("B", 1), "int16": ("h", 2), "uint16": ("H", 2),
    "int32": ("i", 4), "uint32": ("I", 4), "int64": ("q", 8), "uint64": ("Q", 8),
    "float32": ("f", 4), "float64": ("d", 8),
}
_STRINGS = ("string", "wstring")
#: The deepest nesting of message types a schema may have (the project's deepest is 4:
#: a MarkerArray's Marker's Header's Time).
MAX_DEPTH = 16
_SEPARATOR = re.compile(r"^={10,}\s*$", re.M)
_FIELD = re.compile(r"^(?P<type>[\w/]+)(?:<=\d+)?(?P<array>\[(?P<bound><=)?(?P<n>\d*)\])?\s+(?P<name>\w+)(?P<rest>.*)$")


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


def _fields(text: str, package: str, where: str) -> list[tuple[str, str, int | None]]:
    """``[(name, type, count)]`` of one definition; count None for a scalar, -1 for a
    sequence, n for a fixed array. Constants and comments are left out."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None:
            raise BadSchema(f"{where}: line {line[:60]!r} is not a ros2msg field")
        if m["rest"].lstrip().startswith("=") or "=" in m["name"]:
            continue  # a constant: not in the bytes
        count = None
        if m["array"]:
            count = -1 if (m["bound"] or not m["n"]) else int(m["n"])
            if count == 0:
                raise BadSchema(f"{where}: field {m['name']} is an array of size 0")
        out.append((m["name"], _full_name(m["type"], package), count))
    return out


def parse_definitions(type_name: str, text: str) -> dict[str, list]:
    """Every type in a ``ros2msg`` schema text: ``{pkg/msg/Type: [(name, type, count)]}``.

    Raises
    ------
    BadSchema
        A line that is not a field, a section without ``MSG:``, a type used but not defined,
        an array of size 0, a type that contains itself, or nesting deeper than :data:`MAX_DEPTH`.
    """
    type_name = _full_name(type_name, "")
    where = f"schema of {type_name}"
    sections = _SEPARATOR.split(text)
    defs = {type_name: _fields(sections[0], type_name.split("/")[0], where)}
    for sec in sections[1:]:
        head, _, body = sec.strip("\n").partition("\n")
        if not head.startswith("MSG: "):
            raise BadSchema(f"{where}: section {head[:60]!r} has no 'MSG: ' line")
        name = _full_name(head[5:].strip(), "")
        defs[name] = _fields(body, name.split("/")[0], where)
    _check_graph(defs, type_name, where)
    return defs


def _check_graph(defs: dict, root: str, where: str) -> None:
    """Refuse undefined, recursive or too deeply nested types (depth first from ``root``)."""
    heights: dict[str, int] = {}

    def height(t: str, path: list[str]) -> int:
        if t in heights:
            return heights[t]
        if t in path:
            raise BadSchema(f"{where}: type {t} contains itself ({' -> '.join(path[path.index(t):] + [t])})")
        if len(path) >= MAX_DEPTH:
            raise BadSchema(f"{where}: types nested more than {MAX_DEPTH} deep ({' -> '.join(path[:3])} -> ...)")
        h = 0
        for _name, sub, _count in defs[t]:
            if sub in PRIMITIVES or sub in _STRINGS:
                continue
            if sub not in defs:
                raise BadSchema(f"{where}: type {sub} is used by {t} but not defined in the schema")
            h = max(h, height(sub, path + [t]))
        if len(path) + h + 1 > MAX_DEPTH:
            raise BadSchema(f"{where}: types nested more than {MAX_DEPTH} deep (below {t})")
        heights[t] = h + 1
        return h + 1

    height(root, [])


class _Cdr:
    """A cursor over one CDR message (alignment counted from the end of the header)."""

    def __init__(self, data: bytes, defs: dict):
        if len(data) < 4 or data[1] not in (0, 1):
            raise BadSchema("a CDR message without a valid encapsulation header")
        self.data, self.pos, self.defs = memoryview(data)[4:], 0, defs
        self.endian = "<" if data[1] == 1 else ">"
        self.least = {}

    def _need(self, n: int, what: str) -> None:
        if n > len(self.data) - self.pos:
            raise BadSchema(f"{what} needs {n} bytes, the message has {len(self.data) - self.pos} left")

    def primitive(self, code: str, size: int, count: int = 1):
        self.pos += -self.pos % size
        self._need(size * count, f"{count} x {code}")
        vals = struct.unpack_from(f"{self.endian}{count}{code}", self.data, self.pos)
        self.pos += size * count
        return vals

    def string(self) -> str:
        (n,) = self.primitive("I", 4)
        self._need(n, "a string")
        raw = bytes(self.data[self.pos:self.pos + n])
        self.pos += n
        return raw.rstrip(b"\0").decode("utf-8", "replace")

    def least_size(self, type_name: str) -> int:
        """The fewest bytes a value of ``type_name`` takes (at least 1)."""
        if type_name in PRIMITIVES:
            return PRIMITIVES[type_name][1]
        if type_name in _STRINGS:
            return 4
        if type_name not in self.least:
            self.least[type_name] = max(1, sum(4 if c == -1 else self.least_size(t) * (c or 1)
                                               for _n, t, c in self.defs[type_name]))
        return self.least[type_name]

    def value(self, type_name: str, count):
        if count is not None:
            n = self.primitive("I", 4)[0] if count < 0 else count
            if type_name in PRIMITIVES:
                return list(self.primitive(*PRIMITIVES[type_name], n)) if n else []
            self._need(n * self.least_size(type_name), f"{n} x {type_name}")
            return [self.value(type_name, None) for _ in range(n)]
        if type_name in PRIMITIVES:
            return self.primitive(*PRIMITIVES[type_name])[0]
        if type_name in _STRINGS:
            return self.string()
        fields = self.defs[type_name]
        if not fields:  # rosidl's structure_needs_at_least_one_member
            self.primitive("B", 1)
            return {}
        return {name: self.value(t, c) for name, t, c in fields}


def decode_cdr(defs: dict, type_name: str, data: bytes) -> dict:
    """The message ``data`` (CDR bytes) of type ``type_name`` as nested dicts and lists.

    Raises
    ------
    BadSchema
        The bytes are shorter than the definition says (or hold a count larger than they can).
    """
    try:
        return _Cdr(data, defs).value(_full_name(type_name, ""), None)
    except BadSchema as err:
        raise BadSchema(f"a {type_name} message does not match its definition: {err}") from None


def stamp_ns(stamp: dict) -> int:
    """A ``builtin_interfaces`` Time or Duration (decoded) as integer ns."""
    return stamp["sec"] * 1_000_000_000 + stamp["nanosec"]
