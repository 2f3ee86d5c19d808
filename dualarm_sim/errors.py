"""Exceptions that name what went wrong, where, and the allowed range."""

from __future__ import annotations


class DualarmError(Exception):
    """Base class of every error this library raises on purpose."""


def needs_extra(what: str, extra: str) -> str:
    """The one line saying that ``what`` needs an optional extra that is not installed,
    in the form a wheel user types to install it.

    >>> needs_extra("plant.engine = 'mujoco'", "mujoco")
    "plant.engine = 'mujoco' needs the mujoco extra, which is not installed: pip install 'dualarm[mujoco]'"
    """
    return f"{what} needs the {extra} extra, which is not installed: pip install 'dualarm[{extra}]'"


class ParameterError(DualarmError, ValueError):
    """A parameter value is invalid; the message names it, its value and the allowed range."""


class WorkspaceError(DualarmError):
    """An arm cannot reach a point, or reaches it only in a singular configuration.

    Attributes
    ----------
    arm : int
        Index of the arm (0-based; messages print it 1-based, like the paper).
    point : tuple of float
        The grasp point p_WG that was asked for, in metres.
    reach : tuple of float
        The arm's reachable annulus (r_min, r_max) around its base, in metres.
    """

    def __init__(self, message: str, arm: int, point, reach):
        super().__init__(message)
        self.arm = arm
        self.point = tuple(point)
        self.reach = tuple(reach)


class SimulationDiverged(DualarmError):
    """A simulation stopped: the state left the workspace, became non-finite, or blew up.

    Attributes
    ----------
    time : float
        Simulated time (s) at which the run stopped.
    cause : str
        What happened, in words.
    result : object or None
        The partial :class:`~dualarm_sim.simulation.simulator.SimResult` up to that time, if any.
    """

    def __init__(self, time: float, cause: str, result=None):
        super().__init__(f"simulation diverged at t = {time:.4f} s: {cause}")
        self.time = time
        self.cause = cause
        self.result = result
