"""``python -m dualarm_sim.study``: see :mod:`dualarm_sim.study.cli`."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
