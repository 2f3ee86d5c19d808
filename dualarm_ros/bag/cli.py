"""The command line of ``python -m dualarm_ros.bag``: one sub-command per verb module.

A verb is a module of this package with ``HELP``, ``EXAMPLES``, ``add_arguments(parser)``
and ``main(args) -> int`` (the shape of :mod:`dualarm_ros.topic.cli`). :data:`VERBS` holds
those of :data:`VERB_NAMES` that are installed, so the command works while one is missing.

>>> args = build_parser().parse_args(["info", "out/bag", "-t"])
>>> args.verb, str(args.bag_path), args.topic_name, args.verbose
('info', 'out/bag', True, False)
"""

from __future__ import annotations

import argparse
import importlib

from dualarm_sim.cli import parser as command_parser
from dualarm_sim.recordings.errors import BagError

from ..tool.verbs import add_verbs, run_tool

#: The verbs in the order ``--help`` lists them, each the name of a module of this package.
VERB_NAMES = ("info", "play")


def _installed_verbs() -> dict:
    """The verb modules of :data:`VERB_NAMES` that exist; an import error inside one is raised."""
    verbs = {}
    for name in VERB_NAMES:
        try:
            verbs[name] = importlib.import_module(f"{__package__}.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"{__package__}.{name}":
                raise
    return verbs


#: The verbs, each a module with ``HELP``, ``EXAMPLES``, ``add_arguments(parser)`` and ``main(args)``.
VERBS = _installed_verbs()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m dualarm_ros.bag``."""
    parser = command_parser(
        "dualarm-bag",
        "Inspect and replay rosbag2 MCAP bags (those run_all --record and record write, and any "
        "rosbag2 MCAP bag of standard messages), in the formats of ROS 2 Jazzy's ros2 bag.",
        [verb.EXAMPLES[0] for verb in VERBS.values()])
    add_verbs(parser, VERBS)
    return parser



def main(argv: list[str] | None = None) -> int:
    """Run the command on ``argv`` (:func:`~dualarm_ros.tool.verbs.run_tool`; ``--ros-args`` on
    go to a verb that starts a node): what the verb returns (0 on success), 0 after Ctrl-C;
    2 for a bag that cannot be used (:class:`~dualarm_sim.recordings.errors.BagError`: one line on
    stderr naming the bag and what is wrong) and for a usage error. A verb handles its
    signals itself (``bag play``)."""
    return run_tool(build_parser(), VERBS, argv, BagError, lambda _err: 2, stop_signals=False)
