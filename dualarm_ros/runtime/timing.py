"""Per-tick timing: the series a node keeps of its own ticks (ns), and the file it writes
of them at exit for the bench (``timing_file``)."""

from __future__ import annotations

import os
from collections import deque

from rcl_interfaces.msg import ParameterDescriptor


def declare_timing_file(node) -> str:
    """The ``timing_file`` parameter: where the node writes its per-tick timing at exit."""
    node.declare_parameter("timing_file", "", ParameterDescriptor(
        description="write the per-tick timing and publish counts of the whole run to this .npz "
                    "at exit ('' = don't); dualarm_ros.bench reads it", read_only=True))
    return node.get_parameter("timing_file").value


def write_timing(path: str, arrays: dict) -> None:
    """Save ``arrays`` (name -> sequence of numbers, or of strings) as an .npz, written atomically."""
    import numpy as np

    if not path:
        return
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **{k: np.asarray(v) for k, v in arrays.items()})
    os.replace(tmp, path)


class TickTiming:
    """A node's per-tick series, one deque each, an attribute by its name (``tick_late_ns``).

    The newest ``keep`` entries feed the 1 Hz diagnostics; with ``timing_file`` set the whole
    run of ``n_steps`` ticks is kept, and :meth:`write` saves it with the node's counts.
    Appending is the hot path's only cost (a bound deque, no copy).
    """

    def __init__(self, node, names: tuple[str, ...], n_steps: int, keep: int):
        self.file = declare_timing_file(node)
        n_keep = n_steps + 2000 if self.file else keep
        self.series = {name: deque(maxlen=n_keep) for name in names}
        self.__dict__.update(self.series)
        self.n_keep = n_keep

    def write(self, counts: dict) -> None:
        """Save every series and ``counts`` (name -> a number, or a sequence of them) to the
        timing file, if one was asked for."""
        write_timing(self.file, {**self.series, **{k: v if hasattr(v, "__len__") else [v]
                                                   for k, v in counts.items()}})
