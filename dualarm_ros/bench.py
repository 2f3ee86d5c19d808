"""The graph's benchmark: ``python -m dualarm_ros.bench`` (:mod:`dualarm_ros.perf.bench`)."""

import sys

from .perf.bench import main

if __name__ == "__main__":
    sys.exit(main())
