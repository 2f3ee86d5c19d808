"""What a controller reads at one tick: the measurement and the reference sample.

These sit below the controllers (``controller.py``), the reference (``reference.py``) and
the input pairing (``inputs.py``), which all build or read them.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Measurement:
    """What the controller sees at one tick.

    Attributes
    ----------
    t : float
        Time the state was measured (s).
    x, xd : sequence of 2 floats
        Object position p_WO (m) and velocity (m/s), world frame.
    q, qd : sequence of k pairs
        Joint angles (rad) and rates (rad/s), per arm.
    F_e : sequence of k pairs
        Force each end effector applies to the object (N, world frame), as the F/T
        sensor reports it (typically one period old).
    """

    t: float
    x: tuple
    xd: tuple
    q: list
    qd: list
    F_e: list


@dataclass
class ReferenceSample:
    """x_d, xdot_d, xddot_d (m, m/s, m/s^2) and F_Id (N, flat 2k) at one time."""

    x: tuple
    xd: tuple
    xdd: tuple
    F_Id: tuple


def add_noise(rng, sp, sv, sw, x, xd, q, qd, F):
    """The measurements with Gaussian noise of standard deviations ``sp`` (positions: x and
    q), ``sv`` (rates: xd and qd) and ``sw`` (wrenches F) drawn from ``rng`` (a
    ``random.Random``) in this order; a zero deviation draws nothing."""
    g = rng.gauss
    x = (x[0] + g(0.0, sp), x[1] + g(0.0, sp)) if sp else x
    q = [(a + g(0.0, sp), b + g(0.0, sp)) for a, b in q] if sp else q
    xd = (xd[0] + g(0.0, sv), xd[1] + g(0.0, sv)) if sv else xd
    qd = [(a + g(0.0, sv), b + g(0.0, sv)) for a, b in qd] if sv else qd
    F = [(a + g(0.0, sw), b + g(0.0, sw)) for a, b in F] if sw else F
    return x, xd, q, qd, F
