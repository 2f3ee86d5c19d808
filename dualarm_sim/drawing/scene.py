"""What a picture of the cell shows: the arms, the object, the forces, the reference.

One geometry for every way the cell is drawn: the ROS ``viz`` node's 3D markers, the
animation of a recorded run and the animation of an offline result. A :class:`Scene` is
computed from the joint angles by forward kinematics (eq. 8) and from the scenario's
geometry (k arms, any link lengths, grasp offsets), so what is drawn is what the plant
integrates; nothing is drawn from a second model.

The object of the paper is a point mass (sec. 4); it is drawn as a box spanning its grasp
points (:func:`object_box`), centred on x, with the grasp points marked on its sides.

>>> from dualarm_sim.params.scenario import load_scenario
>>> from dualarm_sim.model.chain import MultiArmSystem
>>> sc = load_scenario("paper")
>>> model = MultiArmSystem.from_scenario(sc)
>>> qs = [arm.ik(1.0 + arm.rx, 1.0 + arm.ry) for arm in model.arms]
>>> s = scene_at(model, qs)
>>> s.object_xy.round(12).tolist(), s.grasps.round(12).tolist()
([1.0, 1.0], [[0.8, 1.0], [1.2, 1.0]])
>>> object_box(sc)
(0.4, 0.2)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Drawn length of a force arrow, per newton (m/N): 5 N is drawn 0.1 m long.
FORCE_SCALE_M_PER_N = 0.02
#: Room left around the cell by a view of the whole of it (m): force arrows, marker sizes.
VIEW_MARGIN_M = 0.25


@dataclass
class Scene:
    """The cell at one instant, in the world frame (m, N).

    Attributes
    ----------
    t : float
        Plant time of the state drawn (s).
    bases, elbows, tips : (k, 2) arrays
        Each arm's base, elbow and end effector (forward kinematics, eq. 8).
    object_xy : (2,) array
        The object's position x, from the joints (:mod:`dualarm_sim.model.sensing`).
    grasps : (k, 2) array
        The grasp points x + r_OG_i (eq. 8): the tips, for a rigid grasp.
    forces : (k, 2) array or None
        The force each end effector applies to the object, F_e_i (eq. 1).
    F_Id : (k, 2) array or None
        The desired internal force per arm (eq. 14's F_Id, arranged per arm).
    x_d : (2,) array or None
        The desired object position at ``t``.
    """

    t: float
    bases: np.ndarray
    elbows: np.ndarray
    tips: np.ndarray
    object_xy: np.ndarray
    grasps: np.ndarray
    forces: np.ndarray | None = None
    F_Id: np.ndarray | None = None
    x_d: np.ndarray | None = None
    extras: dict = field(default_factory=dict)

    @property
    def k(self) -> int:
        return len(self.bases)


def scene_at(model, qs, t: float = 0.0, forces=None, F_Id=None, x_d=None) -> Scene:
    """The :class:`Scene` of joint angles ``qs`` ((q1, q2) per arm, rad) of ``model``.

    ``forces`` and ``F_Id`` are flat ``[f1x, f1y, f2x, f2y, ...]`` (N) or per-arm pairs;
    ``x_d`` the desired position (m). Any of them may be None (not drawn).
    """
    k = model.k
    bases, elbows, tips, grasps = [], [], [], []
    ox = oy = 0.0
    for arm, (q1, q2) in zip(model.arms, qs):
        bases.append((arm.bx, arm.by))
        elbows.append((arm.bx + arm.l1 * math.cos(q1), arm.by + arm.l1 * math.sin(q1)))
        tx, ty = arm.fk(q1, q2)
        tips.append((tx, ty))
        ox += tx - arm.rx
        oy += ty - arm.ry
    ox /= k
    oy /= k
    for arm in model.arms:
        grasps.append((ox + arm.rx, oy + arm.ry))
    # floats first, arrays once: this runs for every scene the viz node draws
    return Scene(t=float(t), bases=np.array(bases), elbows=np.array(elbows), tips=np.array(tips),
                 object_xy=np.array((ox, oy)), grasps=np.array(grasps),
                 forces=_per_arm(forces, k, "forces"), F_Id=_per_arm(F_Id, k, "F_Id"),
                 x_d=None if x_d is None else np.asarray(x_d, dtype=float).reshape(2))


def _per_arm(values, k: int, what: str):
    if values is None:
        return None
    a = np.asarray(values, dtype=float)
    if a.size != 2 * k:
        raise ValueError(f"{what} has {a.size} values; a scene of {k} arms needs {2 * k} (x, y per arm)")
    return a.reshape(k, 2)


def object_box(sc) -> tuple[float, float]:
    """The drawn object's width and height (m): the span of the grasp points, and half of
    it in the other direction (at least 0.1 m each), from the scenario's grasp offsets."""
    offs = np.array([a.grasp_offset for a in sc.arms], dtype=float)
    span = offs.max(axis=0) - offs.min(axis=0)
    w = max(float(span[0]), 0.1)
    h = max(float(span[1]), 0.5 * w, 0.1)
    return round(w, 12), round(h, 12)


def extent(sc, samples: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """The corners ``(lo, hi)`` (m, world frame) of a box holding the whole cell over the
    scenario's run, :data:`VIEW_MARGIN_M` around it: the bases, and, for the object at its
    initial position and along the reference path (``samples`` instants of ``sim.duration``),
    each arm's elbow and end effector (inverse kinematics on its elbow branch, eq. 8) and
    the object's box. A point an arm cannot reach is left out for that arm (the run would
    stop there).

    >>> from dualarm_sim.params.scenario import load_scenario
    >>> lo, hi = extent(load_scenario("paper"))
    >>> lo.round(2).tolist(), hi.round(2).tolist()
    ([-0.92, -0.25], [2.49, 1.45])
    """
    from dualarm_sim.errors import WorkspaceError
    from dualarm_sim.model.chain import MultiArmSystem
    from dualarm_sim.reference.trajectory import Reference

    model = MultiArmSystem.from_scenario(sc)
    ref = Reference(sc.reference)
    span = min(sc.sim.duration, ref.end_time)
    xs = [tuple(sc.initial.x)] + [ref.position(t) for t in np.linspace(0.0, span, samples)]
    half = 0.5 * np.array(object_box(sc))
    pts = [np.array([(arm.bx, arm.by) for arm in model.arms])]
    for x, y in xs:
        pts += [np.array([x, y]) - half, np.array([x, y]) + half]
        for arm in model.arms:
            try:
                q1, q2 = arm.ik(x + arm.rx, y + arm.ry)
            except WorkspaceError:
                continue
            pts += [np.array([arm.bx + arm.l1 * math.cos(q1), arm.by + arm.l1 * math.sin(q1)]),
                    np.array(arm.fk(q1, q2))]
    p = np.vstack(pts)
    return p.min(axis=0) - VIEW_MARGIN_M, p.max(axis=0) + VIEW_MARGIN_M


def arrow(start, force, scale: float = FORCE_SCALE_M_PER_N) -> tuple[np.ndarray, np.ndarray]:
    """The start and end point (m) of a force arrow drawn at ``start``."""
    s = np.asarray(start, dtype=float)
    return s, s + scale * np.asarray(force, dtype=float)
