"""``python -m dualarm_ros.foxglove``: see :mod:`dualarm_ros.foxglove.bridge`."""

import sys

from .bridge import main

if __name__ == "__main__":
    sys.exit(main())
