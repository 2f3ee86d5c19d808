"""A :class:`dualarm_sim.scene.Scene` as ``visualization_msgs/MarkerArray``, frame ``world``.

What RViz's and Foxglove's 3D panels draw for the ``viz`` node (``/viz/markers``). The
cell is planar: everything lies in z = 0 of ``world`` (there is no ``/tf``: tf2_msgs is
not on the package index, so every marker is given in ``world`` directly).

Namespaces (``ns``) and ids, stable from message to message so a display updates in place:

| ns | type | id | what |
|---|---|---|---|
| ``bases`` | CUBE_LIST | 0 | each arm's base |
| ``links`` | LINE_STRIP | i | arm i+1: base, elbow, end effector |
| ``joints`` | SPHERE_LIST | 0 | elbows and end effectors |
| ``object`` | CUBE | 0 | the object, a box spanning its grasp points |
| ``grasps`` | SPHERE_LIST | 0 | the grasp points x + r_OG_i |
| ``force`` | ARROW | i | F_e_i, the force arm i+1 applies to the object, at its grasp point |
| ``F_Id`` | ARROW | i | the desired internal force of arm i+1 (fainter) |
| ``reference path`` | LINE_STRIP | 0 | x_d over the last seconds and the window ahead |
| ``x_d`` | SPHERE | 0 | the desired object position now |

Arrows are drawn :data:`dualarm_sim.scene.FORCE_SCALE_M_PER_N` metres per newton.
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from dualarm_sim.scene import arrow

from ..runtime.stamps import set_stamp

FRAME = "world"
#: One colour per arm (cycled), RGBA.
ARM_COLOURS = ((0.12, 0.47, 0.71), (1.0, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
               (0.58, 0.40, 0.74), (0.55, 0.34, 0.29))


def _colour(rgb, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(a))


def _pt(xy) -> Point:
    return Point(x=float(xy[0]), y=float(xy[1]), z=0.0)


def _marker(ns: str, mid: int, kind: int, stamp_ns: int, scale, colour) -> Marker:
    m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD, frame_locked=False, lifetime=Duration())
    m.header.frame_id = FRAME
    set_stamp(m.header.stamp, stamp_ns)
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    m.color = colour
    return m


def scene_markers(scene, box: tuple[float, float], stamp_ns: int, path=None) -> MarkerArray:
    """The markers of ``scene`` (see the table above), stamped ``stamp_ns`` (ROS time, ns).

    ``box`` is the object's drawn (width, height), m (:func:`dualarm_sim.scene.object_box`);
    ``path`` an (n, 2) array of x_d points, or None.
    """
    out = []
    k = scene.k
    bases = _marker("bases", 0, Marker.CUBE_LIST, stamp_ns, (0.08, 0.08, 0.04), _colour((0.3, 0.3, 0.3)))
    bases.points = [_pt(b) for b in scene.bases]
    out.append(bases)
    joints = _marker("joints", 0, Marker.SPHERE_LIST, stamp_ns, (0.05, 0.05, 0.05), _colour((0.2, 0.2, 0.2)))
    for i in range(k):
        rgb = ARM_COLOURS[i % len(ARM_COLOURS)]
        link = _marker("links", i, Marker.LINE_STRIP, stamp_ns, (0.03, 0.0, 0.0), _colour(rgb))
        link.points = [_pt(scene.bases[i]), _pt(scene.elbows[i]), _pt(scene.tips[i])]
        out.append(link)
        joints.points += [_pt(scene.elbows[i]), _pt(scene.tips[i])]
    out.append(joints)
    obj = _marker("object", 0, Marker.CUBE, stamp_ns, (box[0], box[1], 0.05), _colour((0.6, 0.6, 0.65), 0.8))
    obj.pose.position = _pt(scene.object_xy)
    out.append(obj)
    grasps = _marker("grasps", 0, Marker.SPHERE_LIST, stamp_ns, (0.04, 0.04, 0.04), _colour((0.1, 0.1, 0.1)))
    grasps.points = [_pt(g) for g in scene.grasps]
    out.append(grasps)
    for ns, forces, alpha in (("force", scene.forces, 1.0), ("F_Id", scene.F_Id, 0.35)):
        if forces is None:
            continue
        for i in range(k):
            a = _marker(ns, i, Marker.ARROW, stamp_ns, (0.015, 0.03, 0.04),
                        _colour(ARM_COLOURS[i % len(ARM_COLOURS)], alpha))
            a.points = [_pt(p) for p in arrow(scene.grasps[i], forces[i])]
            out.append(a)
    if path is not None and len(path) > 1:
        line = _marker("reference path", 0, Marker.LINE_STRIP, stamp_ns, (0.008, 0.0, 0.0),
                       _colour((0.5, 0.5, 0.5), 0.8))
        line.points = [_pt(p) for p in path]
        out.append(line)
    if scene.x_d is not None:
        xd = _marker("x_d", 0, Marker.SPHERE, stamp_ns, (0.04, 0.04, 0.04), _colour((0.85, 0.1, 0.1), 0.9))
        xd.pose.position = _pt(scene.x_d)
        out.append(xd)
    return MarkerArray(markers=out)
