"""A ``dask worker --preload``: each study task waits for a token file before it runs.

The worker test holds a study at a known point with it: with two tokens in
``$STUDY_GATE_DIR`` exactly two batches run, then each worker waits inside its next task and says so
(``waiting-<pid>``), so a worker killed then dies holding a task, and the test hands out more tokens to let
the rest go. A token is claimed by renaming it, which only one process can do.
"""

import os
import time

import dualarm_sim.experiments.study.engine as engine

# distributed imports a preload file more than once: wrap the original only.
_run_batch = getattr(engine.run_batch, "ungated", engine.run_batch)


def _claim(gate: str) -> None:
    """Take a token; while there is none, ``waiting-<pid>`` says this worker waits in a task."""
    waiting = os.path.join(gate, f"waiting-{os.getpid()}")
    while True:
        for name in sorted(os.listdir(gate)):
            if name.startswith("token-"):
                try:
                    os.rename(os.path.join(gate, name), os.path.join(gate, f"claimed-{name[6:]}-{os.getpid()}"))
                except FileNotFoundError:  # another worker took it first
                    continue
                if os.path.exists(waiting):
                    os.unlink(waiting)
                return
        open(waiting, "w").close()
        time.sleep(0.02)


def gated_run_batch(base, items):
    _claim(os.environ["STUDY_GATE_DIR"])
    return _run_batch(base, items)


gated_run_batch.ungated = _run_batch
# The task's function is pickled by reference (module and name): this is what the worker calls.
engine.run_batch = gated_run_batch
