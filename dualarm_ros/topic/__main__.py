"""``python -m dualarm_ros.topic list|echo|hz ...``: see :mod:`dualarm_ros.topic`."""

from ..runtime import lifeline

# Before the slow imports below (PyYAML now, rclpy when a verb starts its node): a Ctrl-C
# while they load then ends the tool quietly instead of raising from an import.
lifeline.route_signals()

import sys

from .cli import main

sys.exit(main())
