"""Plant, controller and reference as nodes of one process, on one thread.

``python -m dualarm_ros.nodes.compose [--nodes plant,controller,reference] [--collect PATH] --ros-args ...``

What a ROS component container does for C++ nodes: the graph seen from outside is the
same (three nodes, the same topics, QoS and parameters), but messages between the nodes
stay inside one DDS participant, and one thread runs every deadline and callback in time
order, so no node waits for another process to be scheduled. ``run_all --compose``
starts it. Node-specific parameters come in a params file with one section per node
(``plant: ros__parameters: ...``), which is how ``run_all`` passes them.
"""

from __future__ import annotations

import argparse
import sys

NODES = ("plant", "controller", "reference")


def makers(names):
    from .controller import ControllerNode
    from .plant import PlantNode
    from .reference import ReferenceNode
    from .viz import VizNode

    table = {"plant": PlantNode, "controller": ControllerNode, "reference": ReferenceNode, "viz": VizNode}
    unknown = [n for n in names if n not in table]
    if unknown:
        raise SystemExit(f"compose: unknown node(s) {unknown}; allowed: {', '.join(table)}")
    return [table[n] for n in names]


def main(argv=None) -> int:
    from ..runtime.arguments import split_ros_args
    from ..runtime.process import run_nodes

    argv = sys.argv if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m dualarm_ros.nodes.compose", description=__doc__.split("\n\n")[0])
    ap.add_argument("--nodes", default=",".join(NODES),
                    help="comma-separated nodes to run in this process: plant, controller, reference, viz "
                         "(default: the first three)")
    ap.add_argument("--intra", action="store_true",
                    help="wall clock: plant, controller and reference hand their 1 kHz streams and windows to "
                         "each other by call, as rclcpp's intra-process communication (every topic still goes "
                         "out for the other readers; dualarm_ros.runtime.intra)")
    ap.add_argument("--collect", metavar="PATH",
                    help="also collect /object/state and /controller/state in this process and write them "
                         "to PATH (.npz) at exit: run_all's summary on the sim clock "
                         "(dualarm_ros.nodes.collector)")
    args = ap.parse_args(split_ros_args(argv[1:])[0])
    nodes = makers([n for n in args.nodes.split(",") if n])
    intra = None
    if args.intra:
        from ..runtime.intra import IntraProcess

        intra = IntraProcess()
        nodes = [(lambda make=make: make(intra=intra)) if make.__name__ != "VizNode" else make for make in nodes]
    if args.collect:
        from .collector import collector_node

        nodes.append(lambda: collector_node(args.collect, intra))
    # Composed on the wall clock, only the loop thread runs at the real-time priority.
    return run_nodes(nodes, argv, rt_threads=not args.intra)


if __name__ == "__main__":
    sys.exit(main())
