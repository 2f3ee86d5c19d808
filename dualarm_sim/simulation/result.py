"""What one closed-loop run returns, and the divergence checks every loop applies.

Below both loops: :func:`~dualarm_sim.simulation.simulator.simulate` (the Python loop) and
:func:`~dualarm_sim.simulation.closed_loop.run` (the compiled one) build a :class:`SimResult` and stop
on :func:`check_divergence`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualarm_sim.errors import SimulationDiverged
from dualarm_sim.params.scenario import Scenario


@dataclass
class SimResult:
    """Arrays of one run, sampled at the control ticks (N ticks; k arms).

    Attributes
    ----------
    t : (N,) s
    x, xd : (N, 2) object position (m) and velocity (m/s) at t
    x_d, xd_d : (N, 2) reference position and velocity at t
    q, qd : (N, k, 2) joint angles (rad) and rates (rad/s)
    tau : (N, k, 2) torque applied over [t, t + dt) (N*m)
    F_e : (N, k, 2) force each end effector applies to the object at t, under tau (N)
    F_I : (N, 2k) internal force (eq. 7); F_Id : (N, 2k) its reference (N)
    s : (N, 2) sliding variable (m/s); F_hat : (N, 2) fuzzy estimate (N)
    theta : (N, 2, m) fuzzy weights after the update
    diverged : bool; diverged_at : float or None (s); cause : str or None
    wall_time : float, s
    """

    scenario: Scenario
    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    x_d: np.ndarray
    xd_d: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    F_e: np.ndarray
    F_I: np.ndarray
    F_Id: np.ndarray
    s: np.ndarray
    F_hat: np.ndarray
    theta: np.ndarray
    diverged: bool = False
    diverged_at: float | None = None
    cause: str | None = None
    wall_time: float = 0.0
    plant_figures: dict | None = None  # a run on a plant of dualarm_sim.model.plant: its engine, grasp violation

    @property
    def e(self) -> np.ndarray:
        """Tracking error x - x_d, (N, 2) m."""
        return self.x - self.x_d

    @property
    def e_FI(self) -> np.ndarray:
        """Internal-force error F_I - F_Id, (N, 2k) N."""
        return self.F_I - self.F_Id


def check_divergence(t, x, r, F_I, divergence_error, divergence_force) -> None:
    """Raise :class:`~dualarm_sim.errors.SimulationDiverged` when |x - x_d| exceeds
    ``divergence_error`` (m) or a component of |F_I - F_Id| exceeds ``divergence_force`` (N)
    at time ``t`` (s); ``r`` has the reference's ``x`` and ``F_Id``. The loop of ``simulate``
    and the compiled loop's report (``closed_loop.run``) share it."""
    ex, ey = x[0] - r.x[0], x[1] - r.x[1]
    if math.hypot(ex, ey) > divergence_error:
        raise SimulationDiverged(t, f"tracking error |x - x_d| = {math.hypot(ex, ey):.4f} m exceeds "
                                    f"sim.divergence_error = {divergence_error:g} m")
    F_Id = r.F_Id
    worst = abs(F_I[0] - F_Id[0])  # max() over the components, without a generator
    for i in range(1, len(F_I)):
        d = abs(F_I[i] - F_Id[i])
        if d > worst:
            worst = d
    if not worst <= divergence_force:  # also catches NaN
        raise SimulationDiverged(t, f"internal-force error |F_I - F_Id| = {worst:.3g} N exceeds "
                                    f"sim.divergence_force = {divergence_force:g} N")


class Recorder:
    """Rows of the run, appended per tick and turned into arrays once at the end.

    Each field is one flat list holding floats or tuples of floats: those leave the
    garbage collector's tracking after its first pass, so a long run does not make every
    full collection walk millions of per-tick lists.
    """

    FIELDS = ("t", "x", "xd", "x_d", "xd_d", "q", "qd", "tau", "F_e", "F_I", "F_Id", "s", "F_hat",
              "theta")

    def __init__(self):
        self.rows = {k: [] for k in self.FIELDS}

    def result(self, sc: Scenario, wall: float, k: int, m: int, diverged=None) -> SimResult:
        r = self.rows
        n = len(r["t"])

        def arr(name, shape):
            return np.asarray(r[name], dtype=float).reshape((n,) + shape)

        res = SimResult(sc, arr("t", ()), arr("x", (2,)), arr("xd", (2,)), arr("x_d", (2,)),
                        arr("xd_d", (2,)), arr("q", (k, 2)), arr("qd", (k, 2)), arr("tau", (k, 2)),
                        arr("F_e", (k, 2)), arr("F_I", (2 * k,)), arr("F_Id", (2 * k,)), arr("s", (2,)),
                        arr("F_hat", (2,)), arr("theta", (2, m)), wall_time=wall)
        if diverged is not None:
            res.diverged, res.diverged_at, res.cause = True, diverged[0], diverged[1]
        return res
