"""The command line: one sub-command per verb module, and the exit statuses.

>>> args = build_parser().parse_args(["set", "controller", "controller.K_I", "0.6"])
>>> args.verb, args.node_name, args.parameter_name, args.value, args.timeout
('set', 'controller', 'controller.K_I', '0.6', 5.0)
"""

from __future__ import annotations

import argparse

from dualarm_sim.cli import parser as cli_parser

from ..tool.verbs import add_verbs, run_tool
from . import describe, dump, get
from . import list as list_verb
from . import set as set_verb
from .api import ParamError

#: The verbs, each a module with ``HELP``, ``EXAMPLES``, ``add_arguments(parser)`` and ``main(args)``.
VERBS = {"list": list_verb, "get": get, "set": set_verb, "describe": describe, "dump": dump}

PROG = "dualarm-param"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m dualarm_ros.param`` (also ``dualarm-param``)."""
    ap = cli_parser(PROG, "List, get, set, describe and dump the parameters of running nodes, on "
                          "the standard parameter services (the output formats of ROS 2 Jazzy's "
                          "ros2 param; the real ros2 param works on the same nodes).",
                    ["dualarm-param list /controller",
                     "dualarm-param set /controller controller.K_I 0.6",
                     "dualarm-param dump /controller > controller.yaml"])
    add_verbs(ap, VERBS)
    return ap



def main(argv: list[str] | None = None) -> int:
    """Run the tool on ``argv`` (:func:`~dualarm_ros.tool.verbs.run_tool`): exit status 0 on
    success and after SIGINT or SIGTERM; 1 when the node refused or lacks what was asked; 2
    when the node is not in the graph, and on a usage error. Every error is one line on
    stderr."""
    return run_tool(build_parser(), VERBS, argv, ParamError, lambda err: err.code)
