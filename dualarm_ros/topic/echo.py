"""``echo TOPIC [TYPE]``: print each message of a topic as a YAML document.

Each message is written as :func:`~dualarm_ros.topic.to_yaml.message_to_yaml` gives
it, followed by a line ``---``: the text of the Jazzy ``ros2 topic echo``.  Arrays,
sequences and strings longer than ``--truncate-length`` (default 128) are cut, unless
``--full-length`` is given.

``--field a.b`` prints one field.  A message, an array or a sequence is printed as YAML,
as the same field reads inside the whole message's text: ``--field position`` of a
JointState prints ``- 1.0`` lines (``[1.0, 2.0]`` with ``--flow-style``), and the YAML
options (``--no-arr``, ``--truncate-length``, ...) apply.  A single number or string is
printed as Python's ``str`` shows it, as the Jazzy ``ros2 topic echo`` does (``3.25``).
The Jazzy tool prints an array field as Python shows it (``array('d', [1.0, 2.0])``,
its ``echo.py`` prints ``submsg`` itself when it has no ``__slots__``); that is not YAML,
so this tool does not follow it there.

Without ``TYPE`` the type is read from the graph, waiting up to ``--timeout`` seconds
(without it, until a stop) for a publisher.  The QoS adapts to the publishers found
(:func:`~dualarm_ros.topic.api.choose_qos`) unless ``--qos-*`` options fix it.
``--once`` exits after the first message; ``--timeout S`` also ends the wait for
messages after S seconds, with status 0.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..runtime.messages import get_message
from .api import (
    DEFAULT_QOS_DEPTH,
    DEFAULT_SPIN_TIME,
    Session,
    ToolError,
    choose_qos,
    nonnegative_int,
    positive_int,
    positive_seconds,
)
from ..runtime.lifeline import STOP
from .to_yaml import field_to_yaml, message_to_yaml, parse_type

HELP = "Print the messages of a topic as YAML documents"

#: The examples at the end of ``--help``.
EXAMPLES = [
    'dualarm-topic echo /joint_states --once',
    'dualarm-topic echo /joint_states --field position --once',
    'dualarm-topic echo /controller/state --field header.stamp --timeout 5',
]

#: Strings, arrays and sequences longer than this are cut unless ``--full-length``.
DEFAULT_TRUNCATE_LENGTH = 128


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topic_name", metavar="TOPIC",
                        help="the topic to print, e.g. /joint_states")
    parser.add_argument("message_type", metavar="TYPE", nargs="?",
                        help="its type, e.g. sensor_msgs/msg/JointState (default: from the graph)")
    parser.add_argument("--qos-reliability", choices=["reliable", "best_effort"],
                        help="subscribe with this reliability (default: one every publisher "
                             "matches)")
    parser.add_argument("--qos-durability", choices=["volatile", "transient_local"],
                        help="subscribe with this durability (default: one every publisher "
                             "matches)")
    parser.add_argument("--qos-depth", metavar="N", type=positive_int,
                        help=f"subscription queue depth (default: {DEFAULT_QOS_DEPTH})")
    parser.add_argument("--field", default=None,
                        help="print only this field; a.b for field b of field a, "
                             "e.g. header.stamp (default: the whole message)")
    parser.add_argument("--full-length", "-f", action="store_true",
                        help="print strings and arrays whole, however long")
    parser.add_argument("--truncate-length", "-l", metavar="N", type=nonnegative_int,
                        default=DEFAULT_TRUNCATE_LENGTH,
                        help="cut strings and arrays after this many characters or elements "
                             "(default: %(default)s)")
    parser.add_argument("--no-arr", action="store_true",
                        help="print the type and length of arrays instead of their elements")
    parser.add_argument("--no-str", action="store_true",
                        help="print the length of strings instead of their text")
    parser.add_argument("--flow-style", action="store_true",
                        help="print arrays on one line, [a, b, ...]")
    parser.add_argument("--once", action="store_true", help="exit after the first message")
    parser.add_argument("--timeout", metavar="S", type=positive_seconds, default=None,
                        help="give up waiting after S seconds: for a publisher (without "
                             "TYPE) and, again, for messages (default: wait until Ctrl-C)")
    parser.add_argument("--spin-time", metavar="S", type=positive_seconds,
                        default=DEFAULT_SPIN_TIME,
                        help="with TYPE: wait up to S seconds for a publisher before choosing "
                             "the QoS (default: %(default)s)")


# ----------------------------------------------------------------------- fields
def parse_field(text: str) -> list[str]:
    """The field names of ``--field a.b`` (empty parts dropped).

    >>> parse_field("header.stamp"), parse_field(".position.")
    (['header', 'stamp'], ['position'])
    """
    path = [part for part in text.split(".") if part]
    if not path:
        raise ToolError(f"--field {text!r}: names no field")
    return path


def _type_name(msg: Any) -> str:
    package, kind = type(msg).__module__.split(".")[:2]
    return f"{package}/{kind}/{type(msg).__name__}"


def select_field(msg: Any, path: list[str]) -> Any:
    """The value at ``path`` in ``msg``.

    Raises
    ------
    ToolError
        Naming the path and the fields there are, if a part of it is not a field.

    Examples
    --------
    >>> from builtin_interfaces.msg import Time
    >>> select_field(Time(sec=3), ["sec"])
    3
    >>> select_field(Time(), ["secs"])
    Traceback (most recent call last):
    ...
    dualarm_ros.topic.api.ToolError: --field secs: builtin_interfaces/msg/Time has no field \
'secs' (it has sec, nanosec)
    """
    return select_typed_field(msg, path)[0]


def select_typed_field(msg: Any, path: list[str]) -> tuple[Any, str]:
    """The value at ``path`` in ``msg`` and its type string (``sequence<double>``, ...).

    >>> from sensor_msgs.msg import JointState
    >>> select_typed_field(JointState(position=[1.0]), ["position"])
    (array('d', [1.0]), 'sequence<double>')
    """
    value, type_string = msg, ""
    for depth, part in enumerate(path):
        if not hasattr(value, "get_fields_and_field_types"):
            raise ToolError(f"--field {'.'.join(path)}: {'.'.join(path[:depth])!r} is not a "
                            f"message, so it has no field {part!r}")
        fields = value.get_fields_and_field_types()
        if part not in fields:
            raise ToolError(f"--field {'.'.join(path)}: {_type_name(value)} has no field "
                            f"{part!r} (it has {', '.join(fields)})")
        value, type_string = getattr(value, part), fields[part]
    return value, type_string


def format_echo(value: Any, type_string: str | None = None, *,
                truncate_length: int | None = DEFAULT_TRUNCATE_LENGTH, no_arr: bool = False,
                no_str: bool = False, flow_style: bool = False) -> str:
    """The text ``echo`` writes for a message, or for the value ``--field`` selected.

    Parameters
    ----------
    value
        A message, or any field value.
    type_string : str, optional
        The field's type (:func:`select_typed_field`); an array or a sequence is
        printed as YAML only when it is given.
    truncate_length, no_arr, no_str, flow_style
        As in :func:`~dualarm_ros.topic.to_yaml.message_to_yaml`; for messages,
        arrays and sequences.

    Returns
    -------
    str
        A message, an array or a sequence as YAML, a single value as ``str`` shows
        it; then a line ``---``.

    Examples
    --------
    >>> from builtin_interfaces.msg import Time
    >>> print(format_echo(Time(sec=3, nanosec=4)), end="")
    sec: 3
    nanosec: 4
    ---
    >>> from sensor_msgs.msg import JointState
    >>> print(format_echo(*select_typed_field(JointState(position=[1.0, -0.5]), ["position"])), end="")
    - 1.0
    - -0.5
    ---
    >>> print(format_echo(*select_typed_field(Time(sec=3), ["sec"])), end="")
    3
    ---
    """
    options = {"truncate_length": truncate_length, "no_arr": no_arr, "no_str": no_str,
               "flow_style": flow_style}
    if hasattr(value, "get_fields_and_field_types"):
        return message_to_yaml(value, **options) + "---\n"
    if type_string and parse_type(type_string).container is not None:
        return field_to_yaml(value, type_string, **options) + "---\n"
    return str(value) + "\n---\n"


# ----------------------------------------------------------------------- the verb
class _Printer:
    """The subscription callback: writes each message, until the reader of stdout is gone."""

    def __init__(self, args: argparse.Namespace, path: list[str] | None):
        self.path = path
        self.once = args.once
        self.options = {"truncate_length": None if args.full_length else args.truncate_length,
                        "no_arr": args.no_arr, "no_str": args.no_str,
                        "flow_style": args.flow_style}
        self.printed = 0
        self.error: BaseException | None = None

    def __call__(self, msg: Any) -> None:
        if self.error is not None or (self.once and self.printed):
            return
        try:
            value, type_string = (msg, None) if self.path is None else \
                select_typed_field(msg, self.path)
            sys.stdout.write(format_echo(value, type_string, **self.options))
            sys.stdout.flush()
        except BrokenPipeError as e:    # raised again outside the executor, in main()
            self.error = e
        self.printed += 1

    def done(self) -> bool:
        return self.error is not None or (self.once and self.printed > 0)


def main(args: argparse.Namespace) -> int:
    path = None if args.field is None else parse_field(args.field)
    msg_class = None
    if args.message_type is not None:
        try:
            msg_class = get_message(args.message_type)
        except ValueError as e:
            raise ToolError(str(e)) from None

    with Session(args.ros_args) as session:
        topic = session.expand(args.topic_name)
        if msg_class is None:
            msg_class = session.wait_for_type(topic, args.timeout)
            if msg_class is None:
                if STOP.is_set():
                    return 0
                raise ToolError(f"no publisher of {topic} within {args.timeout:g} s; "
                                f"give its type to subscribe anyway")
        else:   # a moment for discovery, so that the QoS can adapt to the publishers
            session.spin(args.spin_time, until=lambda: session.node.count_publishers(topic) > 0)
        if STOP.is_set():
            return 0
        if path is not None:
            select_field(msg_class(), path)     # a wrong --field fails now, not per message
        qos = choose_qos(session.publisher_qos(topic), reliability=args.qos_reliability,
                         durability=args.qos_durability, depth=args.qos_depth)

        printer = _Printer(args, path)
        session.node.create_subscription(msg_class, topic, printer, qos)
        session.spin(args.timeout, until=printer.done)
        if printer.error is not None:
            raise printer.error
    return 0
