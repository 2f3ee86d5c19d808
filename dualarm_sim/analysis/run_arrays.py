"""A run on its control ticks: the one typed set of arrays the metrics and figures take.

Every source of a run produces a :class:`RunArrays`: an offline result
(:meth:`RunArrays.from_result`), a recording (:func:`dualarm_sim.recordings.streams.run_arrays`),
the states run_all collected from a live graph (``dualarm_ros.launch.monitor.collect``) and
the ``run.npz`` it writes (:meth:`RunArrays.load`). :func:`dualarm_sim.analysis.metrics.summarize_arrays`
and :func:`dualarm_sim.drawing.figures.paper_figures` take it, whatever the source.

Row i is control tick ``ticks[i]``, at plant time ``t[i] = ticks[i] * dt``, laid out as
:func:`dualarm_sim.simulation.simulator.simulate` lays out its result: the tracking error of the state
of that tick, the internal-force error of the wrench sample taken at that tick, and the
torque commanded for the period [t, t + dt) that starts there.

>>> import numpy as np
>>> a = RunArrays(ticks=np.arange(3), t=np.arange(3) * 1e-3, e=np.zeros((3, 2)), e_FI=np.zeros((3, 4)),
...               tau=np.zeros((3, 2, 2)))
>>> a.k, a.size, a.x is None
(2, 3, True)
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class RunArrays:
    """The arrays of one run on N control ticks, k arms.

    Attributes
    ----------
    ticks : (N,) int64, the control ticks
    t : (N,) s, plant time of each tick
    e : (N, 2) m, tracking error x - x_d
    e_FI : (N, 2k) N, internal-force error F_I - F_Id (eq. 7)
    tau : (N, k, 2) N*m, torque commanded for [t, t + dt)
    x, x_d : (N, 2) m, object position and its reference; None where the source lacks them
    F_Id : (N, 2k) N, the internal-force reference; None where the source lacks it
    """

    ticks: np.ndarray
    t: np.ndarray
    e: np.ndarray
    e_FI: np.ndarray
    tau: np.ndarray
    x: np.ndarray | None = None
    x_d: np.ndarray | None = None
    F_Id: np.ndarray | None = None

    @property
    def k(self) -> int:
        return self.e_FI.shape[1] // 2

    @property
    def size(self) -> int:
        return int(self.t.size)

    @classmethod
    def from_result(cls, res) -> "RunArrays":
        """The arrays of a :class:`~dualarm_sim.simulation.result.SimResult`."""
        dt = res.scenario.sim.dt
        return cls(ticks=np.rint(np.asarray(res.t) / dt).astype(np.int64), t=res.t, e=res.e,
                   e_FI=np.asarray(res.e_FI), tau=np.asarray(res.tau), x=res.x, x_d=res.x_d,
                   F_Id=np.asarray(res.F_Id))

    def with_reference(self, reference) -> "RunArrays":
        """These arrays with x_d and F_Id evaluated from ``reference`` (a
        :class:`~dualarm_sim.reference.trajectory.Reference`) at each t, and x = e + x_d."""
        samples = [reference.sample(float(ti)) for ti in self.t]
        x_d = np.array([r.x for r in samples], dtype=float).reshape(self.size, 2)
        F_Id = np.array([r.F_Id for r in samples], dtype=float).reshape(self.size, self.e_FI.shape[1])
        return replace(self, x=self.e + x_d, x_d=x_d, F_Id=F_Id)

    def save(self, path, **extra) -> None:
        """``path`` (``.npz``): every array that is there, and ``extra`` arrays beside them."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}
        np.savez(path, **arrays, **extra)

    @classmethod
    def load(cls, path) -> "RunArrays":
        """The arrays :meth:`save` wrote to ``path``."""
        with np.load(Path(path)) as z:
            return cls(**{f.name: z[f.name] for f in fields(cls) if f.name in z.files})
