"""What the verbs share: the session node, graph queries, the QoS choice, argument types.

Every verb runs one :class:`Session`: its own rclpy context with one hidden node
(``_dualarm_topic_<pid>``) and one single-threaded executor.  There is no daemon with a
warm graph cache, so a verb that needs the graph listens for a while first
(:data:`DEFAULT_SPIN_TIME`).  rclpy is imported only when a session starts.
"""

from __future__ import annotations

import argparse
import re
import sys
import time

from ..runtime.messages import get_message
from ..tool.session import ToolSession
from ..runtime.lifeline import STOP
from ..tool.verbs import positive_seconds  # noqa: F401  (the verbs' argument type)

#: Seconds to listen to the graph before ``list`` prints, or before ``echo`` with a
#: given type picks its QoS.  Fast DDS on loopback was measured to need up to ~2.6 s to
#: discover a running participant (the median is well under 0.1 s).
DEFAULT_SPIN_TIME = 3.0

#: Queue depth of an ``echo`` subscription unless ``--qos-depth`` says otherwise.
DEFAULT_QOS_DEPTH = 10


class ToolError(RuntimeError):
    """A failure the user gets as one line on stderr, with exit status 1."""


# ----------------------------------------------------------------------- the session
class Session(ToolSession):
    """One rclpy context, one hidden node (``_dualarm_topic_<pid>``) and its executor, for one
    verb (:class:`~dualarm_ros.tool.session.ToolSession`), with the graph queries of the
    topic verbs.

    Parameters
    ----------
    ros_args : list of str
        ``--ros-args ...`` as given on the command line (may be empty).
    """

    def __init__(self, ros_args: list[str]):
        super().__init__("dualarm_topic", ros_args)

    def expand(self, topic: str) -> str:
        """The fully qualified name of ``topic`` (a relative one in the node's namespace).

        Raises
        ------
        ToolError
            If the name is not a valid topic name.
        """
        from rclpy.exceptions import InvalidTopicNameException
        from rclpy.expand_topic_name import expand_topic_name
        from rclpy.validate_full_topic_name import validate_full_topic_name
        try:
            name = expand_topic_name(topic, self.node.get_name(), self.node.get_namespace())
            validate_full_topic_name(name)
        except (ValueError, InvalidTopicNameException) as e:
            reason = re.sub(r", at \S+:\d+$", "", str(e))     # rcl appends its source line
            raise ToolError(f"{topic!r} is not a valid topic name: {reason}") from None
        return name

    # ------------------------------------------------------------------- graph queries
    def topics(self) -> dict[str, list[str]]:
        """Every topic the node has discovered, with the type names published on it."""
        return {name: list(types) for name, types in self.node.get_topic_names_and_types()}

    def publisher_qos(self, topic: str) -> list:
        """The QoS each discovered publisher of ``topic`` offers."""
        return [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]

    def wait_for_type(self, topic: str, timeout: float | None,
                      patience: float = DEFAULT_SPIN_TIME) -> type | None:
        """Wait until ``topic`` is in the graph, then import the class of its messages.

        Parameters
        ----------
        topic : str
            Fully qualified topic name.
        timeout : float, optional
            Seconds to wait in all; ``None`` waits until a stop request.
        patience : float
            After this many seconds (ordinary discovery time) without the topic, say on
            stderr that it is still awaited, then go on waiting.

        Returns
        -------
        type or None
            The message class, or ``None`` after ``timeout`` or a stop request.

        Raises
        ------
        ToolError
            If the topic carries several types, or one that is not installed.
        """
        def known() -> bool:
            return topic in self.topics()

        start = time.monotonic()
        first = patience if timeout is None else min(patience, timeout)
        if not self.spin(first, until=known):
            if STOP.is_set() or (timeout is not None and first >= timeout):
                return None
            print(f"{topic} is not in the graph after {first:g} s; waiting for a publisher",
                  file=sys.stderr, flush=True)
            rest = None if timeout is None else max(0.0, timeout - (time.monotonic() - start))
            if not self.spin(rest, until=known):
                return None
        types = self.topics()[topic]
        if len(types) > 1:
            raise ToolError(f"{topic} is published with {len(types)} types ({', '.join(types)}); "
                            f"give the type to use")
        try:
            return get_message(types[0])
        except ValueError as e:
            raise ToolError(f"cannot read {topic}: {e}") from None


def is_hidden(topic: str) -> bool:
    """Whether a part of the name starts with ``_`` (how ROS marks hidden topics).

    >>> is_hidden("/_dualarm/probe"), is_hidden("/arm1/wrench")
    (True, False)
    """
    return any(part.startswith("_") for part in topic.split("/"))


# ----------------------------------------------------------------------- QoS
def choose_qos(publishers_qos: list, *, reliability: str | None = None,
               durability: str | None = None, depth: int | None = None):
    """The QoS of a subscription that matches every publisher found.

    A reliable subscription matches only reliable publishers, a transient-local one
    only transient-local publishers.  So each policy takes the stricter value only
    when every publisher offers it; otherwise the looser one, with a note on stderr
    when some publishers offered the stricter one.  With no publishers known, both
    policies are the looser ones.

    Parameters
    ----------
    publishers_qos : list of rclpy.qos.QoSProfile
        What the topic's publishers offer (may be empty).
    reliability : {'reliable', 'best_effort'}, optional
        Use this reliability instead of adapting it.
    durability : {'volatile', 'transient_local'}, optional
        Use this durability instead of adapting it.
    depth : int, optional
        Keep-last depth (default :data:`DEFAULT_QOS_DEPTH`; so is 0).

    Returns
    -------
    rclpy.qos.QoSProfile
        Keep-last ``depth``, with the reliability and durability chosen.

    Examples
    --------
    >>> from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    >>> latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
    ...                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
    >>> q = choose_qos([latched])
    >>> q.reliability.name, q.durability.name, q.depth
    ('RELIABLE', 'TRANSIENT_LOCAL', 10)
    >>> choose_qos([latched], durability="volatile").durability.name
    'VOLATILE'
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    def adapt(forced, policy, strict, loose, what):
        if forced is not None:
            return policy.get_from_short_key(forced)
        offering = sum(getattr(q, what) == strict for q in publishers_qos)
        if publishers_qos and offering == len(publishers_qos):
            return strict
        if offering:
            print(f"{offering} of {len(publishers_qos)} publishers are {strict.name.lower()}; "
                  f"subscribing {loose.name.lower()} so that all of them match", file=sys.stderr)
        return loose

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth if (depth or 0) > 0 else DEFAULT_QOS_DEPTH,
        reliability=adapt(reliability, ReliabilityPolicy, ReliabilityPolicy.RELIABLE,
                          ReliabilityPolicy.BEST_EFFORT, "reliability"),
        durability=adapt(durability, DurabilityPolicy, DurabilityPolicy.TRANSIENT_LOCAL,
                         DurabilityPolicy.VOLATILE, "durability"))


# ----------------------------------------------------------------------- argument types
def positive_int(text: str) -> int:
    """argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive integer")
    return value


def nonnegative_int(text: str) -> int:
    """argparse type: an integer of at least 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a non-negative integer")
    return value

