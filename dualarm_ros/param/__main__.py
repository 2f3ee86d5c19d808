"""``python -m dualarm_ros.param list|get|set|describe|dump ...``: see :mod:`dualarm_ros.param`."""

from ..runtime import lifeline

# Before the slow imports (rclpy): a Ctrl-C while they load ends the tool quietly.
lifeline.route_signals()

import sys

from .cli import main

sys.exit(main())
