"""``dump``: every parameter of a node as a ROS 2 params file, as ``ros2 param dump``.

The output loads with ``--ros-args --params-file FILE`` (and ``run_all --params-file``):
``/node: {ros__parameters: {...}}``, names split at ``.`` into nested maps.
"""

from __future__ import annotations

import argparse

from .api import Session, add_node_arguments, python_value

HELP = "Print every parameter of a node as a ROS 2 params YAML file"
EXAMPLES = ["dualarm-param dump /controller > controller.yaml",
            "python -m dualarm_ros.nodes.reference --ros-args --params-file controller.yaml"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)


def dump_yaml(node_name: str, values: dict, unset: list[str] = ()) -> str:
    """The params file of ``node_name`` with ``values`` (name -> plain value).

    Parameters declared without a value (``unset``) are named in a closing comment: a
    params file cannot hold "no value".

    >>> print(dump_yaml("/controller", {"controller.K_I": 0.5, "arm1.base": [0.0, 1.0], "method": "fuzzy"}))
    /controller:
      ros__parameters:
        arm1:
          base:
          - 0.0
          - 1.0
        controller:
          K_I: 0.5
        method: fuzzy
    <BLANKLINE>
    """
    import yaml

    tree: dict = {}
    for name, value in values.items():
        *parents, leaf = name.split(".")
        d = tree
        for p in parents:
            d = d.setdefault(p, {})
        d[leaf] = value
    text = yaml.safe_dump({node_name: {"ros__parameters": tree}}, default_flow_style=False)
    return text + (f"# declared without a value, left out: {', '.join(unset)}\n" if unset else "")


def _values(session: Session, node: str) -> tuple[dict, list[str]]:
    """name -> plain value of every parameter of ``node``, and the names without a value.

    The node answers a batch with nothing when one parameter in it has no value; such a
    batch is split in halves until the names without a value are found.
    """
    out, unset = {}, []

    def fetch(names: list[str]) -> None:
        values = session.get_values(node, names)
        if len(values) == len(names):
            out.update((n, python_value(v)) for n, v in zip(names, values))
        elif len(names) == 1:
            unset.append(names[0])
        else:
            fetch(names[:len(names) // 2])
            fetch(names[len(names) // 2:])

    names = session.list_names(node)
    if names:
        fetch(names)
    return dict(sorted(out.items())), sorted(unset)


def main(args: argparse.Namespace) -> int:
    with Session(args.ros_args, args.timeout) as session:
        node = session.wait_for_node(args.node_name)
        values, unset = _values(session, node)
    print(dump_yaml(node, values, unset))
    return 0
