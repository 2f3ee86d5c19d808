"""Inspect ROS 2 topics from the command line: ``list``, ``echo`` and ``hz``.

A stand-in for those three verbs of ROS 2 Jazzy's ``ros2 topic``, which cannot be
installed here.  The output formats are the Jazzy tool's, line for line, so its
documentation and habits carry over.

Usage
-----
::

    python -m dualarm_ros.topic list [-t] [-c] [--include-hidden-topics] [--spin-time S]
    python -m dualarm_ros.topic echo TOPIC [TYPE] [--once] [--field FIELD] [--timeout S]
                                [--qos-reliability {reliable,best_effort}]
                                [--qos-durability {volatile,transient_local}]
                                [--qos-depth N] [--full-length | --truncate-length N]
                                [--no-arr] [--no-str] [--flow-style] [--spin-time S]
    python -m dualarm_ros.topic hz TOPIC [--window N] [--count N] [--timeout S]

ROS arguments may follow ``--ros-args``, as for any node.  Each run starts one hidden
node, ``_dualarm_topic_<pid>``: run it with the ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE`` of the graph to inspect.  Every verb exits with
status 0 on SIGINT or SIGTERM, without a traceback.

Layout: one module per verb (:mod:`.list`, :mod:`.echo`, :mod:`.hz`), each with its
arguments and its ``main``; below them :mod:`.api` (the session node, graph queries,
the QoS choice), :mod:`.to_yaml` (messages as YAML) and :mod:`.stop` (stop requests);
:mod:`.cli` puts the verbs together.  The names below are imported on first use, so
that ``python -m dualarm_ros.topic`` can route the signals before anything slow loads.
"""

from __future__ import annotations

from dualarm_sim.exports import lazy_exports

#: The public names, each with the module that defines it.
_EXPORTS = {
    "main": "cli", "build_parser": "cli",
    "message_to_yaml": "to_yaml", "message_to_data": "to_yaml", "parse_type": "to_yaml",
    "FieldType": "to_yaml", "field_to_yaml": "to_yaml",
    "format_echo": "echo", "select_field": "echo", "select_typed_field": "echo",
    "parse_field": "echo",
    "DEFAULT_TRUNCATE_LENGTH": "echo",
    "RateMonitor": "hz", "rate_report": "hz", "DEFAULT_WINDOW_SIZE": "hz",
    "choose_qos": "api", "Session": "api", "ToolError": "api", "DEFAULT_SPIN_TIME": "api",
}

__all__ = list(_EXPORTS)     # imported on first use, by __getattr__


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
