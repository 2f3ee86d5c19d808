"""run_all's command line: its options, the discovery warning, and what a bag records of them.

Every option's help shows its default and ``--help`` ends with examples
(:mod:`dualarm_sim.cli`); the options are checked before anything starts by
:mod:`.preflight`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dualarm_sim.cli import add_duration, add_output, add_scenario, parser

#: The first line of ``--help``.
DESCRIPTION = "Start the whole graph as processes: ``python -m dualarm_ros.run_all [options]``."

#: Printed to stderr once at start with ``--discovery subnet`` (SECURITY.md says why).
SUBNET_WARNING = ("run_all: WARNING: --discovery subnet: DDS discovery and data go to every host on the local "
                  "network, unencrypted and unauthenticated (these ROS 2 wheels have no DDS security); anyone "
                  "there can read the topics, publish to them and change the controller's gains. See SECURITY.md.")


def discovery_warning(args) -> str | None:
    """The warning ``run_all`` prints for these arguments' discovery range (None: none)."""
    return SUBNET_WARNING if getattr(args, "discovery", "localhost") == "subnet" else None


#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-run --clock sim --duration 10          # out/run_all/<date>_<time>, out/run_all/latest",
    "dualarm-run --scenario circle --set controller.K_I=0.5 -o out/circle",
    "dualarm-run --clock sim --record out/bag --params-file my_gains.yaml",
]


def run_info(args) -> dict:
    """What the recorder writes into the bag's metadata: enough to name the run and rerun it."""
    return {"scenario": str(args.scenario), "set": list(args.set or []),
            "params_file": str(args.params_file) if args.params_file else None, "clock": args.clock,
            "duration_s": float(args.duration)}


def build_parser() -> argparse.ArgumentParser:
    """run_all's command line (:mod:`dualarm_sim.cli`: defaults in help, examples at the end)."""
    ap = parser("dualarm-run", DESCRIPTION, EXAMPLES)
    add_duration(ap, 30.0, "plant time to run (s)")
    ap.add_argument("--clock", choices=("wall", "sim"), default="wall",
                    help="wall: real time; sim: lockstep on the plant's /clock, as fast as the CPU allows")
    add_scenario(ap)
    ap.add_argument("--params-file", type=Path, help="ROS 2 params file passed to every node "
                    "(checked against the schema before anything starts)")
    ap.add_argument("--set", action="append", metavar="NAME=VALUE",
                    help="override a parameter on every node, e.g. controller.K_I=0.5 (repeatable)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for the graph (default: inherited)")
    ap.add_argument("--discovery", choices=("localhost", "subnet"), default="localhost",
                    help="DDS discovery range (subnet for multi-host use)")
    ap.add_argument("--record", type=Path, metavar="DIR",
                    help="record the run to a rosbag2 MCAP bag in DIR (a new or empty directory)")
    add_output(ap, "run_all", help="directory summary.json and run.npz are written to")
    ap.add_argument("--startup", type=float, default=4.0, help="wall seconds allowed for start-up (wall clock)")
    ap.add_argument("--verbose", action="store_true", help="children log at info level")
    ap.add_argument("--timing", type=Path, metavar="DIR",
                    help="plant and controller write their per-tick timing of the whole run to DIR/<node>.npz "
                         "(what dualarm_ros.bench reads); the summary then also has the internal-force error "
                         "over ticks commanded in time and the counts of late and held ticks")
    ap.add_argument("--restart", action="append", choices=("controller", "reference"), default=[],
                    metavar="NODE", help="restart this child when it dies (controller or reference; repeatable) "
                                         "instead of stopping the graph")
    ap.add_argument("--rt", action=argparse.BooleanOptionalAction, default=True,
                    help="wall clock: run plant and controller with SCHED_FIFO priority where the OS allows it, "
                         "silently not otherwise (--no-rt turns it off)")
    ap.add_argument("--idle-poll", action="store_true",
                    help="wall clock: for the run, ask the kernel to keep idle CPUs polling instead of sleeping "
                         "(PM QoS, /dev/cpu_dma_latency = 0 us, as cyclictest does), so a loop's timer wake-up "
                         "does not wait for a CPU to leave an idle state. Released when run_all exits; silently "
                         "not where not permitted. Off by default: on this project's test VM it helped a lone "
                         "loop but made the graph's late ticks worse (docs/performance.md)")
    ap.add_argument("--affinity", action="store_true",
                    help="pin plant and controller to the last CPU and the other children to the rest "
                         "(silently not where impossible)")
    ap.add_argument("--cpu-limit", type=float, metavar="CORES",
                    help="run everything (run_all, the graph, the observers) in a cgroup of its own with a CPU "
                         "quota of CORES cores (10 ms period) and no real-time budget: a slower machine, as a "
                         "user without root has it. Needs root and the cgroup v1 cpu controller "
                         "(dualarm_ros/launch/cpulimit.py)")
    ap.add_argument("--compose", action=argparse.BooleanOptionalAction, default=None,
                    help="run plant, controller and reference as nodes of one process on one thread "
                         "(like a component container; on the wall clock they hand their streams over by call, "
                         "as rclcpp's intra-process communication); the topics seen from outside are the same. "
                         "Default: on, off with --restart; --no-compose: one process per node (a node can then "
                         "be killed, restarted or replaced by another process's)")
    ap.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                    help="draw the paper's Figs. 3-6 of the run beside summary.json at the end "
                         "(--no-figures: the summary and run.npz only, a few seconds sooner)")
    ap.add_argument("--viz", action=argparse.BooleanOptionalAction, default=True,
                    help="run the viz node: the arms, the object and the forces as a 3D scene on "
                         "/viz/markers (visualization_msgs/MarkerArray) for RViz and Foxglove, 30 Hz of plant "
                         "time; a process of its own on the wall clock, in the composed graph's process on the sim clock")
    ap.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                    help="serve the graph to the Foxglove app over its WebSocket protocol on PORT (8765 when "
                         "PORT is omitted; off by default): python -m dualarm_ros.foxglove, docs/foxglove.md; "
                         "the scenario's layout is written to the output directory (foxglove_layout.json)")
    ap.add_argument("--foxglove-host", default="127.0.0.1", metavar="ADDR",
                    help="address the Foxglove bridge listens on (0.0.0.0: every interface; the protocol has "
                         "no authentication)")
    ap.add_argument("--foxglove-allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="the bridge also accepts browser pages of this origin (scheme://host[:port]; repeatable); "
                         "always accepted: no Origin (desktop apps, scripts), https://app.foxglove.dev, "
                         "https://lichtblick-suite.github.io")
    ap.add_argument("--foxglove-read-only", action="store_true",
                    help="the bridge refuses every parameter set")
    return ap
