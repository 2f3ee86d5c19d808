"""``python -m dualarm_ros.bag info|play ...``: see :mod:`dualarm_ros.bag.cli`."""

import sys

from .cli import main

sys.exit(main())
