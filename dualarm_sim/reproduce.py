"""``python -m dualarm_sim.reproduce``: the reproduction of the paper's Table 2 and Figs. 3-6; the code is :mod:`dualarm_sim.experiments.reproduce`."""

import sys

from dualarm_sim.experiments.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
