"""``set``: one parameter, as ``ros2 param set`` sets it; the node's answer is printed.

The value is read as YAML (``0.5``, ``[0.3, 0.3]``, ``true``).  A whole number for a
double parameter is sent as a float (``60`` -> ``60.0``).  A name the node does not
declare is refused here, with the nearest names, before anything is sent.
"""

from __future__ import annotations

import argparse
import sys

from .api import ParamError, Session, add_node_arguments, coerce, parse_value

HELP = "Set one parameter of a node"
EXAMPLES = ["dualarm-param set /controller controller.K_I 0.6",
            "dualarm-param set controller controller.k_d 60",
            "ros2 param set /controller controller.K_I 0.6   # the same, with ROS 2's tool"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("parameter_name", metavar="NAME", help="name of the parameter")
    parser.add_argument("value", metavar="VALUE", help="the value, read as YAML (scalar or [list])")


def main(args: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter

    with Session(args.ros_args, args.timeout) as session:
        node = session.wait_for_node(args.node_name)
        descriptors = session.describe(node, [args.parameter_name])
        if not descriptors:
            raise session.undeclared(node, args.parameter_name)
        value = coerce(parse_value(args.value), descriptors[0].type)
        result = session.set_values(node, [Parameter(name=args.parameter_name, value=value)])[0]
    if not result.successful:
        raise ParamError("Setting parameter failed" + (": " + result.reason if result.reason else ""))
    print("Set parameter successful" + (": " + result.reason if result.reason else ""))
    sys.stdout.flush()
    return 0
