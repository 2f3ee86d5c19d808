"""``python -m dualarm_sim.replay``: a recording re-run offline, tick for tick; the code is :mod:`dualarm_sim.experiments.replay`."""

import sys

from dualarm_sim.experiments.replay import main

if __name__ == "__main__":
    sys.exit(main())
