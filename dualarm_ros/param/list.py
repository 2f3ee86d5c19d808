"""``list``: the parameters a node declares, sorted, each on a line ``  name``.

As ``ros2 param list``: with ``NODE`` only that node's names; without it every node's,
each block under a ``/node:`` line.  ``--param-type`` appends ``(type: double)``.
"""

from __future__ import annotations

import argparse
import re
import sys

from .api import ParamError, Session, add_node_arguments, type_name

HELP = "List the parameters of a node (or of every node)"
EXAMPLES = ["dualarm-param list /controller",
            "dualarm-param list controller --filter 'controller\\..*' --param-type",
            "dualarm-param list"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser, node_optional=True)
    parser.add_argument("--filter", metavar="REGEX", help="only the names this regular expression matches")
    parser.add_argument("--param-type", action="store_true", help="print each parameter's type after its name")
    parser.add_argument("--include-hidden-nodes", action="store_true",
                        help="without NODE: also the nodes whose names start with _")


def format_names(names: list[str], types: dict[str, str] | None = None) -> list[str]:
    """The lines of one node's block.

    >>> format_names(["b", "a"]), format_names(["a"], {"a": "double"})
    (['  a', '  b'], ['  a (type: double)'])
    """
    if types is not None:
        return [f"  {n} (type: {types[n]})" for n in sorted(names)]
    return [f"  {n}" for n in sorted(names)]


def main(args: argparse.Namespace) -> int:
    rx = re.compile(args.filter) if args.filter else None
    with Session(args.ros_args, args.timeout) as session:
        if args.node_name:
            nodes = [session.wait_for_node(args.node_name)]
        else:
            session.spin(min(args.timeout, 3.0))   # listen to the graph first
            nodes = session.node_names(args.include_hidden_nodes)
        for node in nodes:
            try:
                names = [n for n in session.list_names(node) if rx is None or rx.match(n)]
                types = ({d.name: type_name(d.type) for d in session.describe(node, names)}
                         if args.param_type and names else None)
            except ParamError as e:
                if args.node_name:
                    raise
                print(f"{node}: {e}", file=sys.stderr)
                continue
            if not args.node_name and names:
                print(f"{node}:")
            for line in format_names(names, types):
                print(line)
    return 0
