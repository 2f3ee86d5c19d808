"""``list``: the topics of the graph, sorted, one a line.

With ``-t`` each line is ``/name [pkg/msg/Type]``; with ``-c`` only their number is
printed.  Hidden topics (a part of the name starting with ``_``) are left out unless
``--include-hidden-topics`` is given.  The tool listens for ``--spin-time`` seconds
before it prints (there is no daemon that would already know the graph).
"""

from __future__ import annotations

import argparse

from .api import DEFAULT_SPIN_TIME, Session, is_hidden, positive_seconds
from ..runtime.lifeline import STOP

HELP = "List the topics of the graph"

#: The examples at the end of ``--help``.
EXAMPLES = [
    'dualarm-topic list -t',
    'dualarm-topic list --count-topics',
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-t", "--show-types", action="store_true",
                        help="print each topic's type after its name")
    parser.add_argument("-c", "--count-topics", action="store_true",
                        help="print only how many topics there are")
    parser.add_argument("--include-hidden-topics", action="store_true",
                        help="include the topics whose names have a part starting with _")
    parser.add_argument("--spin-time", metavar="S", type=positive_seconds,
                        default=DEFAULT_SPIN_TIME,
                        help="listen to the graph for S seconds first (default: %(default)s)")


def format_topics(topics: dict[str, list[str]], *, show_types: bool = False,
                  include_hidden: bool = False) -> list[str]:
    """The lines ``list`` prints for ``topics`` (name to type names).

    >>> graph = {"/b": ["std_msgs/msg/String"], "/_hidden": ["std_msgs/msg/Empty"],
    ...          "/a": ["std_msgs/msg/Int32", "std_msgs/msg/Int64"]}
    >>> format_topics(graph)
    ['/a', '/b']
    >>> format_topics(graph, show_types=True, include_hidden=True)
    ['/_hidden [std_msgs/msg/Empty]', '/a [std_msgs/msg/Int32, std_msgs/msg/Int64]', \
'/b [std_msgs/msg/String]']
    """
    names = sorted(name for name in topics if include_hidden or not is_hidden(name))
    if show_types:
        return [f"{name} [{', '.join(topics[name])}]" for name in names]
    return names


def main(args: argparse.Namespace) -> int:
    with Session(args.ros_args) as session:
        session.spin(args.spin_time)
        if STOP.is_set():
            return 0
        lines = format_topics(session.topics(), show_types=args.show_types,
                              include_hidden=args.include_hidden_topics)
    if args.count_topics:
        print(len(lines))
    else:
        for line in lines:
            print(line)
    return 0
