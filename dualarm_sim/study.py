"""``python -m dualarm_sim.study``: a parameter study (many runs, Dask); the code is :mod:`dualarm_sim.experiments.study.cli`."""

import sys

from dualarm_sim.experiments.study.cli import main

if __name__ == "__main__":
    sys.exit(main())
