"""dualarm_ros: the dualarm_sim model and controller as a ROS 2 Jazzy graph.

The user's commands, each ``python -m dualarm_ros.<command>``:

- ``run_all``: start the graph (plant, controller, reference; optionally the recorder);
- ``record``: record the graph to a rosbag2 MCAP bag; ``analyze``: metrics from a bag;
- ``topic``: ``list``, ``echo`` and ``hz`` on the running graph;
- ``bench``: the loop's benchmark.

The rest is laid out by concern:

- :mod:`dualarm_ros.nodes`: the nodes, thin over :mod:`dualarm_sim`;
- :mod:`dualarm_ros.runtime`: what every node shares (the deadline loop, parameters from
  the schema, diagnostics, process set-up, pre-serialized messages);
- :mod:`dualarm_ros.launch`: the launcher's children and its monitor;
- :mod:`dualarm_ros.bag`: rosbag2 MCAP bags (writing, schemas, repair, reading);
- :mod:`dualarm_ros.perf`: the benchmark and the tools that measure the machine;
- :mod:`dualarm_ros.docgen`: the generated params files and topic pages.

Only standard message types are used, so a full ROS 2 install sees the same graph.
"""

import os as _os

if _os.environ.get("DUALARM_LIFELINE_FD"):
    # A launcher's child (run_all's nodes, recorder, bridge): a stop asked while it is still
    # importing (a run shorter than its start-up) sets the stop flag, as it does once the
    # process runs, instead of a KeyboardInterrupt traceback from inside an import.
    from .runtime.lifeline import route_signals as _route_signals

    _route_signals(patient=False)
