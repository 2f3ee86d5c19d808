"""A tool's verbs on the command line: one sub-command per verb module, the ``--ros-args``
split, and the tool's ``main``.

A verb module (``topic/echo.py``, ``param/get.py``, ``bag/info.py``) has ``HELP``,
``EXAMPLES``, ``add_arguments(parser)`` and ``main(args)``, as ros2cli's verbs.
"""

from __future__ import annotations

import argparse
import sys

from dualarm_sim.cli import command

from ..runtime import lifeline
from ..runtime.arguments import split_ros_args


def add_verbs(ap: argparse.ArgumentParser, verbs: dict) -> None:
    """One sub-command per verb module of a tool (``topic``, ``param``, ``bag``): each module
    has ``HELP``, ``EXAMPLES`` and ``add_arguments(parser)``; its help ends with its examples."""
    sub = ap.add_subparsers(dest="verb", required=True, metavar="{" + ",".join(verbs) + "}")
    for name, verb in verbs.items():
        verb.add_arguments(sub.add_parser(name, help=verb.HELP, description=verb.HELP,
                                          formatter_class=ap.formatter_class,
                                          epilog="Examples:\n" + "\n".join(f"  {e}" for e in verb.EXAMPLES)))


def run_verb(ap: argparse.ArgumentParser, verbs: dict, argv, error, code) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``; from ``--ros-args`` on kept for rclpy in
    ``args.ros_args``) and run the chosen verb's ``main(args)``, returning its exit code.

    An exception of type ``error`` is one line on stderr, ``<verb>: <message>``, and the exit
    code ``code(err)``."""
    ours, ros_args = split_ros_args(argv)
    args = ap.parse_args(ours)
    args.ros_args = ros_args
    try:
        return verbs[args.verb].main(args)
    except error as err:
        print(f"{args.verb}: {err}", file=sys.stderr)
        return code(err)


def positive_seconds(text: str) -> float:
    """argparse type: a duration in seconds, greater than 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} s is not a positive duration")
    return value


@command
def run_tool(ap: argparse.ArgumentParser, verbs: dict, argv, error, code, stop_signals: bool = True) -> int:
    """A tool's ``main``: :func:`run_verb`, with SIGINT and SIGTERM setting
    :data:`~dualarm_ros.runtime.lifeline.STOP` while it runs (``stop_signals``; the handlers before
    are put back after), and 0 after a ``KeyboardInterrupt``. A reader of stdout that goes
    away (``tool | head``) costs the tool only its remaining output (:func:`~dualarm_sim.cli.command`)."""
    previous = lifeline.route_signals() if stop_signals else {}
    try:
        return run_verb(ap, verbs, argv, error, code)
    except KeyboardInterrupt:
        return 0
    finally:
        lifeline.restore_signals(previous)
