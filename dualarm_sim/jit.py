"""Optional compilation of the plant's hot path with numba (the ``fast`` extra).

The plant's formulas are written once, as plain Python functions on floats and tuples.
With numba installed they are also compiled, and the plant's RK4 step runs as one
native call; without it the very same functions run as Python. Nothing else changes:
the same source, the same results (``tests/test_model.py`` checks the compiled and the
Python forms agree to the last bits that matter, 1e-13), the same errors.

- :func:`kernel` marks an entry point called from Python (``numba.njit``, cached on disk
  in ``__pycache__/numba-<hash of the package's sources>``, so only the first run of a
  checkout's sources pays the compilation: ~1-2 s per plant kernel, ~10 s for the closed
  loop).
- :func:`inline` marks a helper: a plain Python function when Python calls it, compiled
  in place when a kernel calls it (``numba.extending.register_jitable``). The controller
  keeps calling these helpers from Python at Python speed, with no dispatch cost.

numba is imported only when a kernel first runs compiled (:func:`kernel` returns a kernel
that compiles, or loads from the cache, on its first call): a process that only runs the
Python form (the ROS nodes, ``graph.compiled_kernels`` false) never imports it.

No environment variable turns compilation off: what runs compiled is an argument
(``compiled=False`` of :func:`~dualarm_sim.simulation.simulator.simulate`, of the plant and of the
controllers), and ``python -m dualarm_sim.bench --python`` times the Python path.
"""

from __future__ import annotations

import importlib.util

#: Whether numba is installed: the default of every ``compiled`` argument.
ENABLED = False
REASON = "numba is not installed (pip install 'dualarm[fast]')"

if importlib.util.find_spec("numba") is not None:
    # numba itself is imported only when a kernel is first run compiled (_numba): the ROS
    # nodes run the Python form, and importing numba cost them 0.13-0.46 s of start-up.
    ENABLED = True
    try:
        from importlib.metadata import version

        REASON = f"numba {version('numba')}"
    except Exception:  # metadata missing: still usable
        REASON = "numba"

#: Helpers marked :func:`inline` before numba was imported; registered with it on import.
_PENDING: list = []
_NUMBA = None


def _numba():
    """numba, imported on first use, with every helper marked :func:`inline` registered."""
    global _NUMBA
    if _NUMBA is None:
        import numba

        numba.config.CACHE_DIR = _cache_dir(numba.config.CACHE_DIR)
        _NUMBA = numba
    from numba.extending import register_jitable

    while _PENDING:
        register_jitable(_PENDING.pop(0))
    return _NUMBA


def _cache_dir(user_dir: str) -> str:
    """Where the compiled kernels are cached: a directory named after a hash of this package's
    sources (every subpackage's too), under ``NUMBA_CACHE_DIR`` if set, else the package's ``__pycache__``.

    numba keys a cached kernel on its own file only, but a kernel compiles in the helpers
    it calls from other modules (the closed loop calls the controller's step, the plant's
    RK4 and the arm's terms): editing one of those must not leave a stale kernel.
    """
    import hashlib
    import os
    import tempfile
    from pathlib import Path

    here = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(here.rglob("*.py")):
        digest.update(path.read_bytes())
    name = f"numba-{digest.hexdigest()[:16]}"
    for base in ([user_dir] if user_dir else []) + [str(here / "__pycache__"),
                                                      os.path.join(tempfile.gettempdir(), f"dualarm-numba-{os.getuid()}")]:
        path = os.path.join(base, name)
        try:
            os.makedirs(path, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    return user_dir


class _Kernel:
    """A kernel compiled on its first call (numba.njit, cached on disk); ``py_func`` is the
    Python function, as on a numba dispatcher."""

    def __init__(self, fn):
        self.py_func = fn
        self._dispatcher = None
        self.__name__, self.__qualname__ = fn.__name__, fn.__qualname__
        self.__doc__, self.__module__ = fn.__doc__, fn.__module__

    def dispatcher(self):
        """The numba dispatcher (importing numba and compiling or loading from the cache)."""
        if self._dispatcher is None:
            self._dispatcher = _numba().njit(cache=True)(self.py_func)
        return self._dispatcher

    def __call__(self, *args):
        return self.dispatcher()(*args)


def kernel(fn):
    """An entry point: compiled (nopython, cached) when numba is available, else ``fn``."""
    if not ENABLED:
        return fn
    return _Kernel(fn)


def inline(fn):
    """A helper that kernels call: ``fn`` itself for Python callers, compiled inside kernels."""
    if not ENABLED:
        return fn
    if _NUMBA is None:
        _PENDING.append(fn)  # registered when numba is imported, before any kernel compiles
    else:
        from numba.extending import register_jitable

        register_jitable(fn)
    return fn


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


def compiled_form(fn):
    """The compiled kernel itself (a numba dispatcher), for callers that call it often."""
    return fn.dispatcher() if isinstance(fn, _Kernel) else fn


def ready(fn, *args) -> float:
    """Compile the kernel ``fn`` for the types of ``args`` now (or load it from the disk
    cache), so that a timed call after it measures the run, not numba; the seconds it took
    (0 for a Python function)."""
    d = compiled_form(fn)
    if not hasattr(d, "compile"):
        return 0.0
    import time

    t0 = time.perf_counter()
    d.compile(tuple(_numba().typeof(a) for a in args))
    return time.perf_counter() - t0


__all__ = ["ENABLED", "REASON", "kernel", "inline", "scratch", "python_form", "compiled_form", "ready"]
