"""The arrays the paper's figures draw (:func:`dualarm_sim.figures.paper_figures`), from
each kind of run: ``t`` (N,) s, ``x`` and ``x_d`` (N, 2) m, ``e_FI`` and ``F_Id`` (N, 2k) N.

Needs no matplotlib: a command without the ``plot`` extra still collects them.
"""

from __future__ import annotations

import numpy as np

from .reference import Reference

def result_arrays(res) -> dict:
    """The arrays :func:`~dualarm_sim.figures.paper_figures` draws, from a SimResult."""
    return {"t": res.t, "x": res.x, "x_d": res.x_d, "e_FI": np.asarray(res.e_FI),
            "F_Id": np.asarray(res.F_Id)}


def error_arrays(sc, t, e, e_FI) -> dict:
    """The arrays :func:`~dualarm_sim.figures.paper_figures` draws, from a run's tracking error ``e`` (N, 2) and
    internal-force error ``e_FI`` (N, 2k) at times ``t`` (N,) and its scenario ``sc``,
    whose reference gives x_d and F_Id (what ``run_all`` collects)."""
    ref = Reference(sc.reference)
    samples = [ref.sample(float(ti)) for ti in t]
    x_d = np.array([r.x for r in samples], dtype=float).reshape(len(t), 2)
    e_FI = np.asarray(e_FI, dtype=float)
    e_FI = e_FI.reshape(len(t), -1) if len(t) else e_FI.reshape(0, e_FI.shape[1] if e_FI.ndim == 2 else 0)
    F_Id = np.array([r.F_Id for r in samples], dtype=float).reshape(len(t), e_FI.shape[1])
    return {"t": np.asarray(t, dtype=float), "x": np.asarray(e, dtype=float) + x_d, "x_d": x_d, "e_FI": e_FI,
            "F_Id": F_Id}
