"""The command line: one sub-command per verb module, and the exit statuses.

>>> args = build_parser().parse_args(["echo", "/joint_states", "--once", "-l", "4"])
>>> args.verb, args.topic_name, args.once, args.truncate_length, args.message_type
('echo', '/joint_states', True, 4, None)
"""

from __future__ import annotations

import argparse

from dualarm_sim.cli import parser as command_parser

from ..tool.verbs import add_verbs, run_tool
from . import echo, hz
from . import list as list_verb
from .api import ToolError

#: The verbs, each a module with ``HELP``, ``add_arguments(parser)`` and ``main(args)``.
VERBS = {"list": list_verb, "echo": echo, "hz": hz}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m dualarm_ros.topic``."""
    parser = command_parser(
        "dualarm-topic",
        "List the topics of a ROS 2 graph, print their messages, measure their rates (in the "
        "output formats of ROS 2 Jazzy's ros2 topic).",
        [echo.EXAMPLES[1], list_verb.EXAMPLES[0], hz.EXAMPLES[0]])
    add_verbs(parser, VERBS)
    return parser



def main(argv: list[str] | None = None) -> int:
    """Run the tool on ``argv`` (:func:`~dualarm_ros.tool.verbs.run_tool`): exit status 0 on
    success and after SIGINT or SIGTERM, 1 on an error (one line on stderr), 2 on a usage
    error (argparse)."""
    return run_tool(build_parser(), VERBS, argv, ToolError, lambda _err: 1)
