"""Per-tick timing files: what plant and controller write at exit for the bench."""

from __future__ import annotations

import os

from rcl_interfaces.msg import ParameterDescriptor

def declare_timing_file(node) -> str:
    """The ``timing_file`` parameter: where the node writes its per-tick timing at exit."""
    node.declare_parameter("timing_file", "", ParameterDescriptor(
        description="write the per-tick timing and publish counts of the whole run to this .npz "
                    "at exit ('' = don't); dualarm_ros.bench reads it", read_only=True))
    return node.get_parameter("timing_file").value


def write_timing(path: str, arrays: dict) -> None:
    """Save ``arrays`` (name -> sequence of numbers) as an .npz, written atomically."""
    import numpy as np

    if not path:
        return
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **{k: np.asarray(v) for k, v in arrays.items()})
    os.replace(tmp, path)

