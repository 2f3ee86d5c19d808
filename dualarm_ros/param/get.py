"""``get``: one parameter's value, as ``ros2 param get`` prints it (``Double value is: 0.5``)."""

from __future__ import annotations

import argparse

from .api import Session, add_node_arguments

HELP = "Print the value of one parameter of a node"
EXAMPLES = ["dualarm-param get /controller controller.K_I",
            "dualarm-param get controller arm1.base --hide-type"]

#: ros2param's label of each type, and the field of ``ParameterValue`` that holds it.
LABELS = {1: ("Boolean value is:", "bool_value"), 2: ("Integer value is:", "integer_value"),
          3: ("Double value is:", "double_value"), 4: ("String value is:", "string_value"),
          5: ("Byte values are:", "byte_array_value"), 6: ("Boolean values are:", "bool_array_value"),
          7: ("Integer values are:", "integer_array_value"), 8: ("Double values are:", "double_array_value"),
          9: ("String values are:", "string_array_value")}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("parameter_name", metavar="NAME", help="name of the parameter")
    parser.add_argument("--hide-type", action="store_true", help="print the value alone")


def format_value(value, hide_type: bool = False) -> str:
    """The line ``get`` prints for a ``ParameterValue``.

    >>> from dualarm_ros.param.api import parse_value
    >>> format_value(parse_value("0.5")), format_value(parse_value("[0.3, 0.4]"))
    ('Double value is: 0.5', 'Double values are: [0.3, 0.4]')
    >>> format_value(parse_value("true"), hide_type=True)
    'True'
    """
    if value.type not in LABELS:
        return "None" if hide_type else "Parameter not set."
    label, field = LABELS[value.type]
    v = getattr(value, field)
    v = v.tolist() if hasattr(v, "tolist") else v
    return str(v) if hide_type else f"{label} {v}"


def main(args: argparse.Namespace) -> int:
    with Session(args.ros_args, args.timeout) as session:
        node = session.wait_for_node(args.node_name)
        values = session.get_values(node, [args.parameter_name])
        if not values:
            if not session.describe(node, [args.parameter_name]):
                raise session.undeclared(node, args.parameter_name)
            print("None" if args.hide_type else "Parameter not set.")   # declared without a value
            return 0
        print(format_value(values[0], args.hide_type))
    return 0
