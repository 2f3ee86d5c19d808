"""ROS messages as the YAML text ``ros2 topic echo`` (Jazzy) prints.

A message is walked through the type strings its class gives in
``get_fields_and_field_types()`` (``double``, ``string<10>``, ``double[36]``,
``sequence<double>``, ``sequence<pkg/Type, 3>``, ...), which :func:`parse_type` reads
into a :class:`FieldType`.  The walk (:func:`message_to_data`) yields plain Python data
in ``.msg`` field order, and PyYAML's safe dumper writes it.

What the Jazzy tool's text looks like, and so what this module produces:

- mappings in block style, nested messages indented by two spaces; sequences in block
  style (``- 1.0`` lines) and, with ``flow_style``, in flow style (``[1.0, 2.0]``)
  while the mappings stay in block style; empty ones as ``[]`` and ``{}``;
- floats as Python's ``repr`` made YAML 1.1 floats (``1.0e-05``, ``-0.0``, ``.nan``,
  ``.inf``); ``float`` (32-bit) values widened to double (``0.10000000149011612``);
- strings quoted only where YAML needs it (``frame_id: ''``, ``key: 'yes'``,
  ``frame_id: world``); octets as the one-character string of the same code point
  (``level: "\\0"``); lines never folded;
- ``truncate_length`` cuts strings, octets and arrays longer than it and marks the
  cut with ``...`` (a last character, or a last element ``'...'``); ``no_arr`` and
  ``no_str`` put a placeholder in place of every array and string.

Examples
--------
>>> from geometry_msgs.msg import Vector3Stamped
>>> msg = Vector3Stamped()
>>> msg.header.frame_id = "world"
>>> msg.vector.x, msg.vector.z = 1.5, 1e-05
>>> print(message_to_yaml(msg), end="")
header:
  stamp:
    sec: 0
    nanosec: 0
  frame_id: world
vector:
  x: 1.5
  y: 0.0
  z: 1.0e-05
"""

from __future__ import annotations

import functools
import importlib
import re
import sys
from dataclasses import dataclass
from typing import Any

import yaml

#: What ``truncate_length`` appends to a cut string, octet or array.
ELLIPSIS = "..."

_SEQUENCE = re.compile(r"sequence<(?P<element>.+?)(?:, (?P<bound>\d+))?>")
_ARRAY = re.compile(r"(?P<element>.+)\[(?P<size>\d+)\]")
_STRING = re.compile(r"(?P<name>w?string)(?:<\d+>)?")


@dataclass(frozen=True)
class FieldType:
    """A field's type, read from its type string.

    Attributes
    ----------
    element : str
        The type of one value: a primitive (``double``, ``int32``, ``boolean``,
        ``octet``, ...), a string (``string``, ``wstring``, with a bound such as
        ``string<10>`` where there is one) or a message (``pkg/Type``).
    container : {None, 'array', 'bounded_sequence', 'sequence'}
        ``None`` for a single value.
    size : int or None
        The length of an array, the bound of a bounded sequence.
    """

    element: str
    container: str | None = None
    size: int | None = None

    @property
    def is_message(self) -> bool:
        return "/" in self.element


@functools.cache
def parse_type(type_string: str) -> FieldType:
    """Read one type string of ``get_fields_and_field_types()``.

    Examples
    --------
    >>> parse_type("double")
    FieldType(element='double', container=None, size=None)
    >>> parse_type("sequence<geometry_msgs/Point>")
    FieldType(element='geometry_msgs/Point', container='sequence', size=None)
    >>> parse_type("sequence<string<5>, 3>")
    FieldType(element='string<5>', container='bounded_sequence', size=3)
    >>> parse_type("double[36]")
    FieldType(element='double', container='array', size=36)
    """
    m = _SEQUENCE.fullmatch(type_string)
    if m:
        if m["bound"] is None:
            return FieldType(m["element"], "sequence")
        return FieldType(m["element"], "bounded_sequence", int(m["bound"]))
    m = _ARRAY.fullmatch(type_string)
    if m:
        return FieldType(m["element"], "array", int(m["size"]))
    return FieldType(type_string)


def _element_name(ftype: FieldType, values: Any) -> str:
    """The element type as ``--no-arr`` names it: ``double``, ``string``, ``pkg/msg/Type``."""
    text = _STRING.fullmatch(ftype.element)
    if text:
        return text["name"]             # the bound of a bounded string is not shown
    if not ftype.is_message:
        return ftype.element
    package, name = ftype.element.split("/")
    for value in values:                # an instance knows its interface kind (msg, action...)
        return f"{package}/{type(value).__module__.split('.')[1]}/{name}"
    return f"{package}/{_interface_kind(package, name)}/{name}"


@functools.cache
def _interface_kind(package: str, name: str) -> str:
    """``msg``, ``srv`` or ``action``: where ``package`` defines the type ``name``."""
    for kind in ("msg", "srv", "action"):
        try:
            module = importlib.import_module(f"{package}.{kind}")
        except ImportError:
            continue
        if hasattr(module, name):
            return kind
    return "msg"


def _placeholder(values: Any, ftype: FieldType) -> str:
    """What ``no_arr`` prints instead of an array or a sequence."""
    name = _element_name(ftype, values)
    if ftype.container == "array":
        return f"<array type: {name}[{ftype.size}]>"
    if ftype.container == "bounded_sequence":
        return f"<sequence type: {name}[{ftype.size}], length: {len(values)}>"
    return f"<sequence type: {name}, length: {len(values)}>"


class _Walk:
    """Message to plain data, with one set of options (see :func:`message_to_data`)."""

    def __init__(self, truncate_length: int | None, no_arr: bool, no_str: bool):
        self.limit = truncate_length
        self.no_arr = no_arr
        self.no_str = no_str

    def message(self, msg: Any) -> dict:
        return {name: self.field(getattr(msg, name), parse_type(type_string))
                for name, type_string in msg.get_fields_and_field_types().items()}

    def field(self, value: Any, ftype: FieldType) -> Any:
        if ftype.container is None:
            return self.element(value, ftype)
        if self.no_arr:
            return _placeholder(value, ftype)
        # numpy arrays (fixed-size numeric arrays) and array.array (numeric sequences)
        # both give Python scalars with tolist(); the rest are lists already
        items = value.tolist() if hasattr(value, "tolist") else list(value)
        cut = self.limit is not None and len(items) > self.limit
        if cut:
            items = items[:self.limit]
        out = [self.element(item, ftype) for item in items]
        return out + [ELLIPSIS] if cut else out

    def element(self, value: Any, ftype: FieldType) -> Any:
        if ftype.is_message:
            return self.message(value)
        if ftype.element == "octet":    # a bytes of length 1: shown as that code point
            value = value.decode("latin-1")
        elif self.no_str and isinstance(value, str):
            return f"<string length: <{len(value)}>>"
        if isinstance(value, str):
            if self.limit is not None and len(value) > self.limit:
                return value[:self.limit] + ELLIPSIS
            return value
        # a number or bool; numpy scalars (possible in a message built by hand) unwrapped
        return value.item() if hasattr(value, "item") else value


def message_to_data(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False) -> dict:
    """Convert a ROS message to plain Python data, in ``.msg`` field order.

    Parameters
    ----------
    msg
        An instance of a generated ROS 2 Python message class.
    truncate_length : int, optional
        Cut strings, octets, arrays and sequences longer than this to this many
        characters or elements and append :data:`ELLIPSIS` (as characters to a
        string, as one more element to a sequence).  ``None`` keeps everything.
    no_arr : bool
        Put ``<array type: double[36]>``, ``<sequence type: double, length: 3>`` or
        ``<sequence type: double[3], length: 2>`` (bounded) in place of every array
        and sequence.
    no_str : bool
        Put ``<string length: <N>>`` in place of every string.

    Returns
    -------
    dict
        Field name to value: ``dict`` for a message, ``list`` for an array or
        sequence, ``str``, ``int``, ``float`` or ``bool`` otherwise.

    Examples
    --------
    >>> from sensor_msgs.msg import JointState
    >>> message_to_data(JointState(name=["a"], position=[0.5, 2.0]), no_str=True)
    {'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': '<string length: <0>>'}, \
'name': ['<string length: <1>>'], 'position': [0.5, 2.0], 'velocity': [], 'effort': []}
    """
    return _Walk(truncate_length, no_arr, no_str).message(msg)


class _EchoDumper(yaml.SafeDumper):
    """PyYAML's safe dumper, with mappings kept in insertion order and in block style.

    ``ros2 topic echo --flow-style`` writes sequences in flow style and mappings in
    block style, so a mapping never takes the dumper's ``default_flow_style``.
    """


def _represent_mapping(dumper: yaml.SafeDumper, data: dict) -> yaml.MappingNode:
    node = dumper.represent_mapping("tag:yaml.org,2002:map", data)
    node.flow_style = None     # the emitter's choice: block, or flow inside a flow sequence
    return node


_EchoDumper.add_representer(dict, _represent_mapping)


def message_to_yaml(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """The YAML text of a ROS message, as ``ros2 topic echo`` prints it (without ``---``).

    Parameters
    ----------
    msg
        An instance of a generated ROS 2 Python message class.
    truncate_length, no_arr, no_str
        As in :func:`message_to_data`.
    flow_style : bool
        Write sequences in flow style (``data: [1.0, 2.0]``).

    Returns
    -------
    str
        One YAML document, ending with a newline.

    Examples
    --------
    >>> from std_msgs.msg import Float32MultiArray
    >>> print(message_to_yaml(Float32MultiArray(data=[0.1, 2.0]), flow_style=True), end="")
    layout:
      dim: []
      data_offset: 0
    data: [0.10000000149011612, 2.0]
    """
    data = message_to_data(msg, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return _dump(data, flow_style)


def _dump(data: Any, flow_style: bool) -> str:
    return yaml.dump(data, Dumper=_EchoDumper, default_flow_style=flow_style, sort_keys=False,
                     allow_unicode=True, width=sys.maxsize)


def field_to_yaml(value: Any, type_string: str, *, truncate_length: int | None = None,
                  no_arr: bool = False, no_str: bool = False, flow_style: bool = False) -> str:
    """The YAML text of one field's value, as it reads inside :func:`message_to_yaml`'s text.

    An array or a sequence is a YAML sequence (``- 1.0`` lines, or ``[1.0, 2.0]`` with
    ``flow_style``), a message a mapping, a sequence of messages a sequence of mappings.

    Parameters
    ----------
    value
        The field's value, as the message holds it (``array.array``, numpy array, list,
        message, number, string).
    type_string : str
        Its type as ``get_fields_and_field_types()`` gives it (``double[36]``, ...).
    truncate_length, no_arr, no_str, flow_style
        As in :func:`message_to_yaml`, whose text (a YAML document ending with a newline)
        this returns for the value alone.

    Examples
    --------
    >>> from array import array
    >>> print(field_to_yaml(array("d", [1.0, -0.5, 1e-05]), "sequence<double>"), end="")
    - 1.0
    - -0.5
    - 1.0e-05
    >>> print(field_to_yaml([], "sequence<double>"), end="")
    []
    """
    data = _Walk(truncate_length, no_arr, no_str).field(value, parse_type(type_string))
    return _dump(data, flow_style)
