"""Optional compilation of the plant's hot path with numba (the ``fast`` extra).

The plant's formulas are written once, as plain Python functions on floats and tuples.
With numba installed they are also compiled, and the plant's RK4 step runs as one
native call; without it the very same functions run as Python. Nothing else changes:
the same source, the same results (``tests/test_model.py`` checks the compiled and the
Python forms agree to the last bits that matter, 1e-13), the same errors.

- :func:`kernel` marks an entry point called from Python (``numba.njit``, cached on disk
  next to the source, so only the first run in a checkout pays the ~1-2 s compilation
  per signature).
- :func:`inline` marks a helper: a plain Python function when Python calls it, compiled
  in place when a kernel calls it (``numba.extending.register_jitable``). The controller
  keeps calling these helpers from Python at Python speed, with no dispatch cost.

``DUALARM_JIT=0`` in the environment turns compilation off (the Python path), for
debugging or comparison: ``DUALARM_JIT=0 python -m dualarm_sim.bench``.
"""

from __future__ import annotations

import os

ENABLED = False
REASON = "numba is not installed (pip install 'dualarm[fast]')"

if os.environ.get("DUALARM_JIT", "1").strip() == "0":
    REASON = "turned off by DUALARM_JIT=0"
else:
    try:
        import numba
        from numba.extending import register_jitable
    except ImportError:
        pass
    else:
        ENABLED = True
        REASON = f"numba {numba.__version__}"


def kernel(fn):
    """An entry point: compiled (nopython, cached) when numba is available, else ``fn``."""
    if not ENABLED:
        return fn
    return numba.njit(cache=True)(fn)


def inline(fn):
    """A helper that kernels call: ``fn`` itself for Python callers, compiled inside kernels."""
    if not ENABLED:
        return fn
    return register_jitable(fn)


def scratch(n: int, compiled: bool | None = None):
    """A float buffer of length ``n`` for a kernel's outputs: a numpy array for compiled
    kernels, a list for Python ones (element access on a list is what Python does fastest)."""
    if ENABLED if compiled is None else compiled:
        import numpy as np
        return np.zeros(n)
    return [0.0] * n


def python_form(fn):
    """The uncompiled Python function behind a kernel (the kernel itself without numba)."""
    return getattr(fn, "py_func", fn)


__all__ = ["ENABLED", "REASON", "kernel", "inline", "scratch", "python_form"]
