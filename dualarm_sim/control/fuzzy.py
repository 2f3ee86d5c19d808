"""Fuzzy basis (eq. 19), estimator (eq. 20) and adaptive law (eq. 18).

Each object axis j has its own single-input fuzzy system with Gaussian memberships
mu_b(u) = exp(-((u - c_b) / sigma)^2), b = 1..m (NB NS ZO PS PB in the paper, sec. 4).
The functions work in place on float buffers (lists or arrays) and are compiled inside
the closed-loop kernel (:func:`~dualarm_sim.jit.inline`).

>>> import math
>>> z = fuzzy_basis(0.0, (-math.pi/6, -math.pi/12, 0.0, math.pi/12, math.pi/6), math.pi/24)
>>> round(sum(z), 12), max(range(5), key=lambda b: z[b])
(1.0, 2)
"""

from __future__ import annotations

import math
from math import exp

from dualarm_sim.jit import inline


def fuzzy_basis(u: float, centers, width: float) -> list[float]:
    """Normalised membership vector zeta(u) of eq. (19), for one input.

    Computed as a softmax of -((u - c) / width)^2, so it stays finite and sums to one
    even far outside every set (where the printed quotient would be 0/0).

    Parameters
    ----------
    u : float
        The fuzzy input (object velocity, position or error; see ControllerParams).
    centers : sequence of float
        Membership centres c_b.
    width : float
        Membership width sigma (> 0).

    Returns
    -------
    list of float, length len(centers)
    """
    z = [0.0] * len(centers)
    fuzzy_basis_into(u, centers, width, z)
    return z


@inline
def fuzzy_basis_into(u, centers, width, z):
    """:func:`fuzzy_basis` into the buffer ``z`` (length len(centers))."""
    # Three passes (squared distances, exponentials, normalisation), as plain loops over
    # the buffers with a running index (the fastest form in Python): this runs twice per
    # control tick.
    zmin = math.inf
    b = 0
    for c in centers:
        # d * d, not d ** 2: CPython's ** is libm pow, which misrounds about 1 square in
        # 1,000 here, and numba squares by multiplying: one rounding for both forms.
        d = (u - c) / width
        zb = d * d
        z[b] = zb
        if zb < zmin:
            zmin = zb
        b += 1
    total = 0.0
    b = 0
    for zb in z:
        eb = exp(zmin - zb)
        z[b] = eb
        total += eb
        b += 1
    b = 0
    for eb in z:
        z[b] = eb / total
        b += 1


@inline
def fuzzy_estimate(theta, zeta):
    """F_hat_j = Theta_j^T zeta_j (eq. 20)."""
    acc = 0.0
    for t, z in zip(theta, zeta):
        acc += t * z
    return acc


@inline
def adapt_weights(theta, zeta, s_j, gamma, dt):
    """One explicit-Euler step of dTheta_j/dt = -Gamma^-1 s_j zeta_j (eq. 18), in place."""
    rate = -dt * s_j / gamma
    b = 0
    for z in zeta:
        theta[b] += rate * z
        b += 1
