"""Inspect ROS 2 topics from the command line: ``list``, ``echo`` and ``hz``.

A self-contained stand-in for the three most used verbs of the ROS 2 Jazzy topic
command-line tool, which cannot be installed in this environment.  Output formats
match the Jazzy tool line for line, so its documentation and habits carry over.

Usage
-----
::

    python -m dualarm_ros.topic list [-t] [-c] [--include-hidden-topics] [--spin-time S]
    python -m dualarm_ros.topic echo TOPIC [TYPE] [--once] [--field FIELD] [--timeout S]
                                [--qos-reliability {reliable,best_effort}]
                                [--qos-durability {volatile,transient_local}]
                                [--qos-depth N] [--full-length | --truncate-length N]
                                [--no-arr] [--no-str] [--flow-style] [--spin-time S]
    python -m dualarm_ros.topic hz TOPIC [--window N] [--count N] [--timeout S]

``list``
    Prints the topic names, sorted, one per line; with ``-t`` each line is
    ``/name [pkg/msg/Type]``.  Hidden topics (a path element starting with ``_``) are
    left out unless ``--include-hidden-topics`` is given.  There is no daemon, so the
    tool listens for ``--spin-time`` seconds (default 3.0: loopback discovery was
    measured to take up to ~2.6 s) before it prints.
``echo``
    Prints every message as a YAML document followed by a line ``---``, exactly as
    the Jazzy tool does (see :func:`message_to_yaml`).  Arrays, sequences and
    strings longer than 128 elements are truncated with ``...`` unless
    ``--full-length`` is given.  ``--field a.b`` prints only that field: a
    sub-message as YAML, anything else as Python prints it.  If ``TYPE`` is
    omitted it is read from the graph, waiting up to ``--timeout`` seconds (forever
    without it) for a publisher.  Unless overridden, the QoS adapts to the
    publishers found: reliable if all of them are reliable, transient_local if all
    of them are transient_local, otherwise best_effort / volatile; depth 10.
    ``--once`` exits after the first message; ``--timeout S`` stops waiting for
    messages after S seconds (exit status 0, as in the Jazzy tool).
``hz``
    Prints, about once per second while messages arrive, the two lines::

        average rate: 20.003
        \tmin: 0.049s max: 0.051s std dev: 0.00042s window: 41

    computed from the receive times (``time.monotonic``) of the last ``--window``
    messages (default 10000).  The subscription is raw (no deserialisation) and
    best effort, so it keeps up with kHz topics and connects to any publisher.
    ``--count N`` exits after N reports; ``--timeout S`` gives up after S seconds
    (exit status 1 if the ``--count`` reports were not all printed by then).

Every verb exits with status 0 on SIGINT or SIGTERM, without a traceback.  ROS
arguments may follow ``--ros-args`` as for any ROS node.  Each invocation starts
one hidden node, ``_dualarm_topic_<pid>``; run it with the same ``ROS_DOMAIN_ID``
and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` as the graph you want to inspect.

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

import signal
import threading

_STOP = threading.Event()   # set by SIGINT / SIGTERM; every wait loop polls it


def _on_signal(signum, frame) -> None:
    _STOP.set()


if __name__ == "__main__":
    # catch an early Ctrl-C before the slower imports below, not only once main() runs
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)

import argparse  # noqa: E402
import array  # noqa: E402
import importlib  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import OrderedDict, deque  # noqa: E402
from typing import Any, Callable, Optional  # noqa: E402

import numpy  # noqa: E402
import yaml  # noqa: E402

#: Default truncation of arrays, sequences and strings by ``echo`` (as in Jazzy).
DEFAULT_TRUNCATE_LENGTH = 128
#: Default number of intervals ``hz`` averages over (as in Jazzy).
DEFAULT_WINDOW_SIZE = 10000
#: Default queue depth of the ``echo`` subscription.
DEFAULT_ECHO_DEPTH = 10
#: Queue depth of the raw ``hz`` subscription (deep enough to ride out scheduling hiccups).
HZ_DEPTH = 100
#: Default seconds to listen for the graph before ``list`` prints / ``echo`` picks a QoS.
#: Fast DDS on loopback was measured to need up to ~2.6 s to discover a running
#: participant (median well under 0.1 s); there is no daemon keeping a warm graph cache.
DEFAULT_SPIN_TIME = 3.0

_POLL = 0.1                 # seconds; the longest a wait loop sleeps between polls


class ToolError(RuntimeError):
    """An error reported to the user as one line on stderr, exit status 1."""


# ------------------------------------------------------------------------ YAML conversion
class _MessageDumper(yaml.Dumper):
    """PyYAML's default dumper plus an insertion-ordered mapping for :class:`OrderedDict`."""


def _represent_ordereddict(dumper: yaml.Dumper, data: OrderedDict) -> yaml.nodes.MappingNode:
    items = [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()]
    return yaml.nodes.MappingNode("tag:yaml.org,2002:map", items)


_MessageDumper.add_representer(OrderedDict, _represent_ordereddict)


def _type_name(value_type: Any) -> str:
    """Name of an element type from ``SLOT_TYPES`` (``double``, ``string``, ``pkg/Type``)."""
    from rosidl_parser import definition as d
    if isinstance(value_type, d.BasicType):
        return value_type.typename
    if isinstance(value_type, d.AbstractString):
        return "string"
    if isinstance(value_type, d.AbstractWString):
        return "wstring"
    if isinstance(value_type, d.NamedType):
        return value_type.name
    if isinstance(value_type, d.NamespacedType):
        return "/".join(value_type.namespaced_name())
    return "unknown"


def _abbreviate_array_info(value: Any, field_type: Any) -> str:
    """The placeholder ``--no-arr`` prints instead of an array or sequence."""
    from rosidl_parser import definition as d
    name = _type_name(field_type.value_type)
    if isinstance(field_type, d.Array):
        return "<array type: {0}[{1}]>".format(name, field_type.size)
    if isinstance(field_type, d.BoundedSequence):
        return "<sequence type: {0}[{1}], length: {2}>".format(
            name, field_type.maximum_size, len(value))
    if isinstance(field_type, d.UnboundedSequence):
        return "<sequence type: {0}, length: {1}>".format(name, len(value))
    return "unknown"


def _convert_value(value: Any, *, field_type: Any = None, truncate_length: Optional[int] = None,
                   no_arr: bool = False, no_str: bool = False) -> Any:
    """Turn one field value into plain Python data for YAML.

    Parameters
    ----------
    value
        The field value: a primitive, ``bytes``, ``str``, a list, ``array.array``,
        ``numpy.ndarray``, a mapping or a message.
    field_type
        The field's entry of ``SLOT_TYPES``; only needed for ``no_arr``.
    truncate_length, no_arr, no_str
        As in :func:`message_to_ordereddict`.

    Returns
    -------
    object
        ``bytes`` become a ``str`` of the same code points; ``array.array`` and
        ``numpy.ndarray`` become lists of Python scalars (``numpy`` scalars are
        unwrapped with ``.item()``); messages become :class:`OrderedDict`.
    """
    if isinstance(value, bytes):
        if truncate_length is not None and len(value) > truncate_length:
            value = "".join(chr(c) for c in value[:truncate_length]) + "..."
        else:
            value = "".join(chr(c) for c in value)
    elif isinstance(value, str):
        if no_str:
            value = "<string length: <{0}>>".format(len(value))
        elif truncate_length is not None and len(value) > truncate_length:
            value = value[:truncate_length] + "..."
    elif isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        typename = tuple if isinstance(value, tuple) else list
        kw = dict(truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
        if no_arr and field_type is not None:
            value = _abbreviate_array_info(value, field_type)
        elif truncate_length is not None and len(value) > truncate_length:
            value = typename([_convert_value(v, **kw) for v in value[:truncate_length]] + ["..."])
        else:
            value = typename([_convert_value(v, **kw) for v in value])
    elif isinstance(value, dict):   # includes OrderedDict
        new_value = OrderedDict() if isinstance(value, OrderedDict) else {}
        for k, v in value.items():
            new_value[_convert_value(k)] = _convert_value(
                v, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
        value = new_value
    elif isinstance(value, numpy.number):
        value = value.item()
    elif not isinstance(value, (bool, float, int)):
        value = message_to_ordereddict(
            value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return value


def message_to_ordereddict(msg: Any, *, truncate_length: Optional[int] = None,
                           no_arr: bool = False, no_str: bool = False) -> OrderedDict:
    """Convert a ROS message to an :class:`OrderedDict` in ``.msg`` field order.

    Parameters
    ----------
    msg
        An instance of a generated ROS 2 Python message class.
    truncate_length : int, optional
        Cut strings, ``bytes``, arrays and sequences longer than this to this many
        elements and append ``'...'`` (as a character for strings, as an element
        for sequences).  ``None`` keeps everything.
    no_arr : bool
        Replace arrays and sequences by a placeholder such as
        ``<sequence type: double, length: 3>``.
    no_str : bool
        Replace strings by ``<string length: <N>>``.

    Returns
    -------
    OrderedDict
        Field name to converted value, nested for sub-messages.

    Notes
    -----
    Field names come from ``msg.get_fields_and_field_types()`` and are paired with
    ``msg.SLOT_TYPES`` (the generator emits both in ``.msg`` order), so no message
    type is special-cased.
    """
    d = OrderedDict()
    for field_name, field_type in zip(msg.get_fields_and_field_types().keys(), msg.SLOT_TYPES):
        d[field_name] = _convert_value(
            getattr(msg, field_name, None), field_type=field_type,
            truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return d


def message_to_yaml(msg: Any, *, truncate_length: Optional[int] = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """Convert a ROS message to the YAML text the Jazzy topic echo prints.

    Parameters
    ----------
    msg
        An instance of a generated ROS 2 Python message class.
    truncate_length, no_arr, no_str
        As in :func:`message_to_ordereddict`.
    flow_style : bool
        Emit collections in YAML flow style (``[1.0, 2.0]``) instead of block style.

    Returns
    -------
    str
        PyYAML's default dump (``allow_unicode=True``, unlimited line width) of
        :func:`message_to_ordereddict`: nested messages indented by two spaces,
        sequences as block lists, empty ones as ``[]``, strings quoted only where
        YAML needs it (``frame_id: ''``, ``frame_id: world``), floats as ``repr``
        made YAML-1.1 safe (``1.0e-05``, ``.inf``, ``.nan``).  Ends with a newline.
    """
    return yaml.dump(
        message_to_ordereddict(msg, truncate_length=truncate_length, no_arr=no_arr,
                               no_str=no_str),
        Dumper=_MessageDumper, allow_unicode=True, width=sys.maxsize,
        default_flow_style=flow_style)


def get_message(type_name: str) -> type:
    """Import a message class from its name.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (as the graph reports it) or ``pkg/Type``.

    Returns
    -------
    type
        The generated message class.

    Raises
    ------
    ValueError
        If the name is malformed or no such message class is installed.

    Examples
    --------
    >>> get_message("sensor_msgs/msg/JointState").__name__
    'JointState'
    """
    parts = type_name.strip("/").split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError("The passed message type is invalid: %r" % type_name)
    try:
        cls = getattr(importlib.import_module("%s.msg" % parts[0]), parts[2])
    except (ImportError, AttributeError) as e:
        raise ValueError("The passed message type is invalid: %r (%s)" % (type_name, e)) from None
    if not hasattr(cls, "get_fields_and_field_types"):
        raise ValueError("The passed message type is invalid: %r" % type_name)
    return cls


# ------------------------------------------------------------------------ ROS session
class _Session:
    """One rclpy context with one hidden node and its own single-threaded executor.

    rclpy's signal handlers are not installed; SIGINT / SIGTERM set :data:`_STOP`
    instead, and every wait here polls it at least every :data:`_POLL` seconds.
    """

    def __init__(self, ros_args: list[str]):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(args=["dualarm_topic"] + ros_args, context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = None
        self.executor = None
        try:
            self.node = rclpy.create_node(
                "_dualarm_topic_%d" % os.getpid(), context=self.context,
                start_parameter_services=False,
                parameter_overrides=[Parameter("start_type_description_service", value=False)],
                automatically_declare_parameters_from_overrides=True)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> "_Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut the context down (idempotent)."""
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=0.5)
            self.executor = None
        if self.node is not None:
            self.node.destroy_node()
            self.node = None
        self._rclpy.try_shutdown(context=self.context)

    def spin(self, duration: Optional[float] = None,
             until: Optional[Callable[[], bool]] = None) -> bool:
        """Process callbacks until ``until()`` is true, ``duration`` passes or a stop signal.

        Parameters
        ----------
        duration : float, optional
            Seconds; ``None`` waits without limit.
        until : callable, optional
            Checked before the first and after every processed callback.

        Returns
        -------
        bool
            ``True`` if ``until()`` became true.
        """
        end = None if duration is None else time.monotonic() + duration
        while not _STOP.is_set():
            if until is not None and until():
                return True
            left = _POLL if end is None else min(_POLL, end - time.monotonic())
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=left)
        return until is not None and until()

    def expand(self, topic: str) -> str:
        """Fully qualified, validated name of ``topic`` (relative names use the node's namespace)."""
        from rclpy.exceptions import InvalidTopicNameException
        from rclpy.expand_topic_name import expand_topic_name
        from rclpy.validate_full_topic_name import validate_full_topic_name
        try:
            name = expand_topic_name(topic, self.node.get_name(), self.node.get_namespace())
            validate_full_topic_name(name)
        except (ValueError, InvalidTopicNameException) as e:
            raise ToolError(str(e)) from None
        return name

    def topic_types(self, topic: str) -> Optional[list[str]]:
        """Types the graph reports for the fully qualified ``topic``, or ``None`` if unknown."""
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                return list(types)
        return None

    def wait_for_type(self, topic: str, timeout: Optional[float],
                      quiet_time: float = DEFAULT_SPIN_TIME) -> Optional[type]:
        """Wait until ``topic`` appears in the graph and import its message class.

        Parameters
        ----------
        topic : str
            Fully qualified topic name.
        timeout : float, optional
            Seconds to wait in all; ``None`` waits until a stop signal.
        quiet_time : float
            If the topic is still unknown after this many seconds (normal
            discovery time), print the Jazzy tool's warning to stderr and go on
            waiting.

        Returns
        -------
        type or None
            The message class; ``None`` on timeout or stop signal.
        """
        def known() -> bool:
            return self.topic_types(topic) is not None

        start = time.monotonic()
        first = quiet_time if timeout is None else min(quiet_time, timeout)
        if not self.spin(first, until=known):
            if _STOP.is_set() or (timeout is not None and first >= timeout):
                return None
            print("WARNING: topic [%s] does not appear to be published yet" % topic,
                  file=sys.stderr, flush=True)
            rest = None if timeout is None else max(0.0, timeout - (time.monotonic() - start))
            if not self.spin(rest, until=known):
                return None
        types = self.topic_types(topic)
        if len(types) > 1:
            raise ToolError("Cannot echo topic '%s', as it contains more than one type: [%s]"
                            % (topic, ", ".join(types)))
        try:
            return get_message(types[0])
        except ValueError:
            raise ToolError("The message type '%s' is invalid" % types[0]) from None


def _is_hidden(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("/"))


# ------------------------------------------------------------------------ list
def _cmd_list(args: argparse.Namespace) -> int:
    with _Session(args.ros_args) as s:
        s.spin(args.spin_time)
        if _STOP.is_set():
            return 0
        topics = sorted(
            (name, list(types)) for name, types in s.node.get_topic_names_and_types()
            if args.include_hidden_topics or not _is_hidden(name))
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print("%s [%s]" % (name, ", ".join(types)) if args.show_types else name)
    return 0


# ------------------------------------------------------------------------ echo
def choose_qos(publishers_qos: list, *, reliability: Optional[str] = None,
               durability: Optional[str] = None, depth: Optional[int] = None):
    """QoS for an echo subscription that connects to every publisher found.

    Parameters
    ----------
    publishers_qos : list of rclpy.qos.QoSProfile
        The offered QoS of the topic's publishers (may be empty).
    reliability : {'reliable', 'best_effort'}, optional
        Forces the reliability instead of adapting it.
    durability : {'volatile', 'transient_local'}, optional
        Forces the durability instead of adapting it.
    depth : int, optional
        Keep-last queue depth (default :data:`DEFAULT_ECHO_DEPTH`).

    Returns
    -------
    rclpy.qos.QoSProfile
        Keep-last; reliable only if all publishers are reliable, transient_local
        only if all are transient_local, otherwise best_effort / volatile (the
        Jazzy rule; with no publishers, best_effort / volatile).  Mixed cases print
        the Jazzy tool's note to stderr.
    """
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile,
                           QoSReliabilityPolicy)
    n = len(publishers_qos)
    n_reliable = sum(q.reliability == QoSReliabilityPolicy.RELIABLE for q in publishers_qos)
    n_transient = sum(q.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for q in publishers_qos)
    profile = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST,
                         depth=depth if depth is not None and depth > 0 else DEFAULT_ECHO_DEPTH,
                         reliability=QoSReliabilityPolicy.BEST_EFFORT,
                         durability=QoSDurabilityPolicy.VOLATILE)
    if reliability is not None:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(reliability)
    elif n and n_reliable == n:
        profile.reliability = QoSReliabilityPolicy.RELIABLE
    elif n_reliable:
        print("Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. "
              "Falling back to QoSReliabilityPolicy.BEST_EFFORT as it will connect "
              "to all publishers", file=sys.stderr)
    if durability is not None:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(durability)
    elif n and n_transient == n:
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    elif n_transient:
        print("Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. "
              "Falling back to QoSDurabilityPolicy.VOLATILE as it will connect "
              "to all publishers", file=sys.stderr)
    return profile


def _select_field(msg: Any, path: Optional[list[str]]) -> Any:
    if not path:
        return msg
    value = msg
    for part in path:
        try:
            value = getattr(value, part)
        except AttributeError as ex:
            raise ToolError("Invalid field '%s': %s" % (".".join(path), ex)) from None
    return value


def format_echo(value: Any, *, truncate_length: Optional[int] = DEFAULT_TRUNCATE_LENGTH,
                no_arr: bool = False, no_str: bool = False, flow_style: bool = False) -> str:
    """Text ``echo`` prints for one message (or selected field), ending with ``---``.

    Parameters
    ----------
    value
        A message, or the value of a field selected with ``--field``.
    truncate_length, no_arr, no_str, flow_style
        As in :func:`message_to_yaml`.

    Returns
    -------
    str
        A message as YAML, anything else as ``print`` shows it, then ``---\\n``.

    Examples
    --------
    >>> from builtin_interfaces.msg import Time
    >>> print(format_echo(Time(sec=3, nanosec=4)), end="")
    sec: 3
    nanosec: 4
    ---
    >>> print(format_echo(2.5), end="")
    2.5
    ---
    """
    if not hasattr(value, "__slots__"):
        return "%s\n---\n" % (value,)
    return message_to_yaml(value, truncate_length=truncate_length, no_arr=no_arr,
                           no_str=no_str, flow_style=flow_style) + "---\n"


def _cmd_echo(args: argparse.Namespace) -> int:
    field = None
    if args.field is not None:
        field = [f for f in args.field.split(".") if f]
        if not field:
            raise ToolError("Invalid field value '%s'" % args.field)
    msg_class = None
    if args.message_type is not None:
        try:
            msg_class = get_message(args.message_type)
        except ValueError:
            raise ToolError("The passed message type is invalid") from None
    truncate = None if args.full_length else args.truncate_length

    with _Session(args.ros_args) as s:
        topic = s.expand(args.topic_name)
        if msg_class is None:
            msg_class = s.wait_for_type(topic, args.timeout)
            if msg_class is None:
                if _STOP.is_set():
                    return 0
                raise ToolError("Could not determine the type for the passed topic")
        else:
            # give discovery a moment so the QoS can adapt to the publishers
            s.spin(args.spin_time, until=lambda: s.node.count_publishers(topic) > 0)
        if _STOP.is_set():
            return 0
        qos = choose_qos([i.qos_profile for i in s.node.get_publishers_info_by_topic(topic)],
                         reliability=args.qos_reliability, durability=args.qos_durability,
                         depth=args.qos_depth)

        state = {"received": 0, "error": None}

        def callback(msg):
            if state["error"] is not None or (args.once and state["received"]):
                return
            try:
                text = format_echo(_select_field(msg, field), truncate_length=truncate,
                                   no_arr=args.no_arr, no_str=args.no_str,
                                   flow_style=args.flow_style)
                sys.stdout.write(text)
                sys.stdout.flush()
            except (ToolError, BrokenPipeError) as e:
                state["error"] = e
            state["received"] += 1

        s.node.create_subscription(msg_class, topic, callback, qos)
        s.spin(args.timeout, until=lambda: (state["error"] is not None
                                             or (args.once and state["received"] > 0)))
        if state["error"] is not None:
            raise state["error"]
    return 0


# ------------------------------------------------------------------------ hz
class RateMonitor:
    """Interval statistics over receive times, printed like the Jazzy topic hz.

    Parameters
    ----------
    window_size : int
        Number of most recent inter-arrival intervals kept.

    Notes
    -----
    Same bookkeeping as the Jazzy tool: the first message only starts the clock;
    the first time intervals exist, the report clock starts; afterwards a report
    is due whenever the latest message arrived at least one second after the
    latest reported one.  Times are integer nanoseconds.

    Examples
    --------
    >>> m = RateMonitor(window_size=100)
    >>> reports = []
    >>> for k in range(12):                  # a message every 0.1 s
    ...     m.add(k * 100_000_000)
    ...     reports.append(m.report())
    >>> [r.splitlines() for r in reports if r is not None]
    [['average rate: 10.000', '\\tmin: 0.100s max: 0.100s std dev: 0.00000s window: 11']]
    """

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE):
        self.window_size = window_size
        self.times: deque[int] = deque(maxlen=window_size)
        self.msg_t0 = -1
        self.msg_tn = 0
        self.last_printed_tn = 0

    def add(self, now_ns: int) -> None:
        """Record a message received at ``now_ns`` (nanoseconds)."""
        if self.msg_t0 < 0 or self.msg_t0 > now_ns:
            self.msg_t0 = self.msg_tn = now_ns
            self.times.clear()
        else:
            self.times.append(now_ns - self.msg_tn)
            self.msg_tn = now_ns

    def stats(self) -> Optional[tuple[float, int, int, float, int]]:
        """``(rate_hz_per_ns, min_ns, max_ns, std_ns, n)`` if a report is due, else ``None``."""
        if not self.times:
            return None
        if self.last_printed_tn == 0:
            self.last_printed_tn = self.msg_tn
            return None
        if self.msg_tn < self.last_printed_tn + 1e9:
            return None
        times = self.times
        n = len(times)
        mean = sum(times) / n
        rate = 1.0 / mean if mean > 0.0 else 0
        std_dev = math.sqrt(sum((x - mean) ** 2 for x in times) / n)
        self.last_printed_tn = self.msg_tn
        return rate, min(times), max(times), std_dev, n

    def report(self) -> Optional[str]:
        """The two report lines (without final newline) if a report is due, else ``None``."""
        ret = self.stats()
        if ret is None:
            return None
        rate, min_delta, max_delta, std_dev, window = ret
        return ("average rate: %.3f\n\tmin: %.3fs max: %.3fs std dev: %.5fs window: %s"
                % (rate * 1e9, min_delta * 1e-9, max_delta * 1e-9, std_dev * 1e-9, window))


def _cmd_hz(args: argparse.Namespace) -> int:
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
    deadline = None if args.timeout is None else time.monotonic() + args.timeout

    def left() -> Optional[float]:
        return None if deadline is None else max(0.0, deadline - time.monotonic())

    with _Session(args.ros_args) as s:
        topic = s.expand(args.topic_name)
        msg_class = s.wait_for_type(topic, left())
        if msg_class is None:
            if _STOP.is_set():
                return 0
            raise ToolError("topic [%s] has no publisher after %g s" % (topic, args.timeout))

        monitor = RateMonitor(args.window_size)
        clock = time.monotonic_ns
        s.node.create_subscription(
            msg_class, topic, lambda _raw: monitor.add(clock()),
            QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=HZ_DEPTH,
                       reliability=QoSReliabilityPolicy.BEST_EFFORT,
                       durability=QoSDurabilityPolicy.VOLATILE),
            raw=True)
        reports = 0
        spin_once = s.executor.spin_once
        while not _STOP.is_set():
            remaining = left()
            if remaining is not None and remaining <= 0:
                break
            spin_once(timeout_sec=_POLL if remaining is None else min(_POLL, remaining))
            text = monitor.report()
            if text is not None:
                print(text, flush=True)
                reports += 1
                if args.count is not None and reports >= args.count:
                    return 0
    if _STOP.is_set() or args.count is None:
        return 0
    print("hz: %d of %d reports within %g s" % (reports, args.count, args.timeout),
          file=sys.stderr)
    return 1


# ------------------------------------------------------------------------ command line
def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value <= 0:
        raise argparse.ArgumentTypeError("value must be a positive integer")
    return value


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError("value must be a non-negative integer")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("Expects a floating point number") from None
    if not value > 0.0:
        raise argparse.ArgumentTypeError("Value must be positive")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m dualarm_ros.topic``."""
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_ros.topic",
        description="List, echo and measure the rate of ROS 2 topics "
                    "(output formats as in ROS 2 Jazzy).")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="{list,echo,hz}")

    p = verbs.add_parser("list", help="Output a list of available topics")
    p.add_argument("-t", "--show-types", action="store_true",
                   help="Additionally show the topic type")
    p.add_argument("-c", "--count-topics", action="store_true",
                   help="Only display the number of topics discovered")
    p.add_argument("--include-hidden-topics", action="store_true",
                   help="Consider hidden topics as well")
    p.add_argument("--spin-time", type=_positive_float, default=DEFAULT_SPIN_TIME,
                   help="Seconds to wait for discovery (default: %(default)s)")

    p = verbs.add_parser("echo", help="Output messages from a topic")
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("message_type", nargs="?",
                   help="Type of the ROS message (e.g. 'std_msgs/msg/String'); "
                        "read from the graph if omitted")
    p.add_argument("--qos-reliability", choices=["reliable", "best_effort"],
                   help="Reliability to subscribe with (default: compatible with the publishers)")
    p.add_argument("--qos-durability", choices=["volatile", "transient_local"],
                   help="Durability to subscribe with (default: compatible with the publishers)")
    p.add_argument("--qos-depth", metavar="N", type=_positive_int,
                   help="Queue size to subscribe with (default: %d)" % DEFAULT_ECHO_DEPTH)
    p.add_argument("--field", type=str, default=None,
                   help="Echo a selected field of a message; use '.' to select sub-fields "
                        "(e.g. 'header.stamp')")
    p.add_argument("--full-length", "-f", action="store_true",
                   help="Output all elements of arrays, bytes and strings longer than "
                        "'--truncate-length'")
    p.add_argument("--truncate-length", "-l", type=_nonnegative_int,
                   default=DEFAULT_TRUNCATE_LENGTH,
                   help="The length to truncate arrays, bytes and strings to "
                        "(default: %(default)s)")
    p.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    p.add_argument("--no-str", action="store_true", help="Don't print string fields of messages")
    p.add_argument("--flow-style", action="store_true", help="Print collections in flow style")
    p.add_argument("--once", action="store_true",
                   help="Print the first message received and then exit")
    p.add_argument("--timeout", metavar="S", type=_positive_float, default=None,
                   help="Seconds to wait for a publisher (if TYPE is omitted) and, "
                        "separately, for messages")
    p.add_argument("--spin-time", type=_positive_float, default=DEFAULT_SPIN_TIME,
                   help="With TYPE given: at most this many seconds to wait for a publisher "
                        "before choosing the QoS (default: %(default)s)")

    p = verbs.add_parser("hz", help="Print the average receiving rate to screen")
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("--window", "-w", dest="window_size", type=_positive_int,
                   default=DEFAULT_WINDOW_SIZE, metavar="N",
                   help="window size, in # of messages, for calculating rate "
                        "(default: %(default)s)")
    p.add_argument("--count", type=_positive_int, default=None, metavar="N",
                   help="Exit after N reports")
    p.add_argument("--timeout", metavar="S", type=_positive_float, default=None,
                   help="Give up after S seconds (status 1 if --count was not reached)")
    return parser


def main(argv: Optional[list[str]] = None) -> int:
    """Run the tool.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``); anything
        after ``--ros-args`` is passed to rclpy.

    Returns
    -------
    int
        0 on success or after SIGINT / SIGTERM, 1 on errors, 2 on usage errors.
    """
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _on_signal)
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        ros_args: list[str] = []
        if "--ros-args" in argv:
            i = argv.index("--ros-args")
            argv, ros_args = argv[:i], argv[i:]
        args = build_parser().parse_args(argv)
        args.ros_args = ros_args
        command = {"list": _cmd_list, "echo": _cmd_echo, "hz": _cmd_hz}[args.verb]
        try:
            return command(args)
        except ToolError as e:
            print(str(e), file=sys.stderr)
            return 1
        except BrokenPipeError:
            # reader went away (e.g. piped into head): no more output, no traceback
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
            except OSError:
                pass
            return 0
    except KeyboardInterrupt:
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
