"""Inspect and tune a running node's parameters: ``list``, ``get``, ``set``, ``describe``, ``dump``.

A stand-in for those verbs of ROS 2 Jazzy's ``ros2 param``, which cannot be installed
here.  It calls the same ``rcl_interfaces`` services every node offers
(``/NODE/list_parameters``, ``get_parameters``, ``set_parameters``,
``describe_parameters``), so the real ``ros2 param`` works on the same graph, and prints
in ros2param's formats.

Usage
-----
::

    python -m dualarm_ros.param list [NODE] [--filter REGEX] [--param-type]
    python -m dualarm_ros.param get NODE NAME [--hide-type]
    python -m dualarm_ros.param set NODE NAME VALUE
    python -m dualarm_ros.param describe NODE NAME [NAME ...]
    python -m dualarm_ros.param dump NODE > node.yaml      # loadable with --params-file

``NODE`` is given with or without its leading ``/``.  ``VALUE`` is read as a YAML scalar
or list, as ros2param reads it (``0.5``, ``true``, ``[0.3, 0.3]``, ``text``); a whole
number given for a floating-point parameter is sent as a float.  Exit status: 0 on
success (and after SIGINT or SIGTERM), 1 when the node refused or lacks what was asked
(a refused set, an undeclared parameter), 2 when the node is not in the graph after
``--timeout`` seconds or on a usage error.

Layout: one module per verb (:mod:`.list`, :mod:`.get`, :mod:`.set`, :mod:`.describe`,
:mod:`.dump`), each with its arguments and its ``main``; below them :mod:`.api` (the
session node, the service calls, values and their types); :mod:`.cli` puts the verbs
together.  Stop requests use :data:`dualarm_ros.runtime.lifeline.STOP`.
"""

from __future__ import annotations

from dualarm_sim.exports import lazy_exports

#: The public names, each with the module that defines it.
_EXPORTS = {
    "main": "cli", "build_parser": "cli",
    "Session": "api", "ParamError": "api", "absolute_node_name": "api", "parse_value": "api",
    "python_value": "api", "type_name": "api",
    "format_value": "get", "format_descriptor": "describe", "dump_yaml": "dump",
}

__all__ = list(_EXPORTS)     # imported on first use, by __getattr__


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
