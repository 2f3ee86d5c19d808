"""``describe``: type, description and constraints of parameters, as ``ros2 param describe``."""

from __future__ import annotations

import argparse

from .api import Session, add_node_arguments, type_name

HELP = "Print the type, description and constraints of parameters of a node"
EXAMPLES = ["dualarm-param describe /controller controller.K_I",
            "dualarm-param describe controller controller.K_I controller.k_d"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("parameter_names", metavar="NAME", nargs="+", help="names of the parameters")


def format_descriptor(d) -> list[str]:
    """The lines ``describe`` prints for one ``ParameterDescriptor`` (ros2param's layout).

    >>> from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
    >>> d = ParameterDescriptor(name="controller.K_I", type=3, description="gain",
    ...     floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)])
    >>> print("\\n".join(format_descriptor(d)))
    Parameter name: controller.K_I
      Type: double
      Description: gain
      Constraints:
        Min value: 0.0
        Max value: 10.0
    """
    lines = [f"Parameter name: {d.name}", f"  Type: {type_name(d.type)}"]
    if d.description:
        lines.append(f"  Description: {d.description}")
    lines.append("  Constraints:")
    if d.read_only:
        lines.append("    Read only: true")
    ranges = list(d.floating_point_range) + list(d.integer_range)
    if ranges:
        lines += [f"    Min value: {ranges[0].from_value}", f"    Max value: {ranges[0].to_value}"]
        if ranges[0].step:
            lines.append(f"    Step: {ranges[0].step}")
    if d.additional_constraints:
        lines.append(f"    Additional constraints: {d.additional_constraints}")
    return lines


def main(args: argparse.Namespace) -> int:
    with Session(args.ros_args, args.timeout) as session:
        node = session.wait_for_node(args.node_name)
        descriptors = session.describe(node, args.parameter_names)
        if not descriptors:   # the node answers nothing if one name is undeclared
            declared = set(session.list_names(node))
            missing = next(n for n in args.parameter_names if n not in declared)
            raise session.undeclared(node, missing)
        for d in descriptors:
            print("\n".join(format_descriptor(d)))
    return 0
