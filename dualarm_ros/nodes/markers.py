"""A :class:`dualarm_sim.drawing.scene.Scene` as ``visualization_msgs/MarkerArray``, frame ``world``.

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

Arrows are drawn :data:`dualarm_sim.drawing.scene.FORCE_SCALE_M_PER_N` metres per newton.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from dualarm_sim.drawing.scene import FORCE_SCALE_M_PER_N

from ..runtime.cdr import encode
from ..runtime.stamps import NS_PER_S, set_stamp

FRAME = "world"
#: One colour per arm (cycled), RGBA.
ARM_COLOURS = ((0.12, 0.47, 0.71), (1.0, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
               (0.58, 0.40, 0.74), (0.55, 0.34, 0.29))


class MarkerSpec(NamedTuple):
    """One marker of a scene: what it is (``ns`` .. ``colour``, the same from scene to
    scene) and where (``position``, ``points``: the numbers that move)."""

    ns: str
    id: int
    kind: int
    scale: tuple
    colour: tuple  # (r, g, b, a)
    position: object = None  # [x, y] of pose.position, m, or None (the origin)
    points: object = None    # [x, y] pairs, m (a list, or an (n, 2) array), or None (no points)


def marker_specs(scene, box: tuple[float, float], path=None) -> list[MarkerSpec]:
    """The markers of ``scene`` in the order of the table above; ``box`` and ``path`` as for
    :func:`scene_markers`. Points are lists of ``[x, y]`` (the path: the array given)."""
    bases, elbows, tips, grasps = (a.tolist() for a in (scene.bases, scene.elbows, scene.tips, scene.grasps))
    k = scene.k
    out = [MarkerSpec("bases", 0, Marker.CUBE_LIST, (0.08, 0.08, 0.04), (0.3, 0.3, 0.3, 1.0), points=bases)]
    for i in range(k):
        out.append(MarkerSpec("links", i, Marker.LINE_STRIP, (0.03, 0.0, 0.0), (*_arm_rgb(i), 1.0),
                              points=[bases[i], elbows[i], tips[i]]))
    out.append(MarkerSpec("joints", 0, Marker.SPHERE_LIST, (0.05, 0.05, 0.05), (0.2, 0.2, 0.2, 1.0),
                          points=[p for i in range(k) for p in (elbows[i], tips[i])]))
    out.append(MarkerSpec("object", 0, Marker.CUBE, (box[0], box[1], 0.05), (0.6, 0.6, 0.65, 0.8),
                          position=scene.object_xy.tolist()))
    out.append(MarkerSpec("grasps", 0, Marker.SPHERE_LIST, (0.04, 0.04, 0.04), (0.1, 0.1, 0.1, 1.0), points=grasps))
    for ns, forces, alpha in (("force", scene.forces, 1.0), ("F_Id", scene.F_Id, 0.35)):
        if forces is None:
            continue
        for i, (f, g) in enumerate(zip(forces.tolist(), grasps)):
            # dualarm_sim.drawing.scene.arrow: from the grasp point, FORCE_SCALE_M_PER_N m per N
            end = [g[0] + FORCE_SCALE_M_PER_N * f[0], g[1] + FORCE_SCALE_M_PER_N * f[1]]
            out.append(MarkerSpec(ns, i, Marker.ARROW, (0.015, 0.03, 0.04), (*_arm_rgb(i), alpha), points=[g, end]))
    if path is not None and len(path) > 1:
        out.append(MarkerSpec("reference path", 0, Marker.LINE_STRIP, (0.008, 0.0, 0.0), (0.5, 0.5, 0.5, 0.8),
                              points=path))
    if scene.x_d is not None:
        out.append(MarkerSpec("x_d", 0, Marker.SPHERE, (0.04, 0.04, 0.04), (0.85, 0.1, 0.1, 0.9),
                              position=scene.x_d.tolist()))
    return out


def _arm_rgb(i: int) -> tuple:
    return ARM_COLOURS[i % len(ARM_COLOURS)]


def _pt(xy) -> Point:
    return Point(x=float(xy[0]), y=float(xy[1]), z=0.0)


def _marker(spec: MarkerSpec, stamp_ns: int) -> Marker:
    m = Marker(ns=spec.ns, id=spec.id, type=spec.kind, action=Marker.ADD, frame_locked=False, lifetime=Duration())
    m.header.frame_id = FRAME
    set_stamp(m.header.stamp, stamp_ns)
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in spec.scale)
    m.color = ColorRGBA(r=float(spec.colour[0]), g=float(spec.colour[1]), b=float(spec.colour[2]),
                        a=float(spec.colour[3]))
    if spec.position is not None:
        m.pose.position = _pt(spec.position)
    if spec.points is not None:
        m.points = [_pt(p) for p in spec.points]
    return m


def scene_markers(scene, box: tuple[float, float], stamp_ns: int, path=None) -> MarkerArray:
    """The markers of ``scene`` (see the table above), stamped ``stamp_ns`` (ROS time, ns).

    ``box`` is the object's drawn (width, height), m (:func:`dualarm_sim.drawing.scene.object_box`);
    ``path`` an (n, 2) array of x_d points, or None.
    """
    return MarkerArray(markers=[_marker(spec, stamp_ns) for spec in marker_specs(scene, box, path)])


class SceneSerializer:
    """:func:`scene_markers` as serialized CDR bytes, without building a message.

    ``serialize(scene, stamp_ns, path)`` returns the bytes of
    ``scene_markers(scene, box, stamp_ns, path)`` (``runtime.cdr.encode``'s, which are
    rclpy's with zero padding; ``tests/test_markers.py`` checks them byte for byte). A
    Marker is some 300 bytes of which only the stamp, a position and the points change from
    scene to scene, and building and converting the message objects took 2-3 ms a scene
    here. So each layout (which markers, which of them have a position, how many points;
    a handful in a run) is serialized once with sentinel numbers and their offsets found;
    a scene is then that template with its numbers written in place, and the path's
    points (24 bytes each, which keeps the alignment of everything after them) spliced in.
    """

    def __init__(self, box: tuple[float, float]):
        self.box = box
        self._layouts = {}

    def serialize(self, scene, stamp_ns: int, path=None) -> bytes:
        specs = marker_specs(scene, self.box, path)
        key = tuple((s.ns, s.id, s.kind, s.scale, s.colour, s.position is None, _shape(s.points)) for s in specs)
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = _Layout(specs)
        return layout.pack(specs, stamp_ns)


def _shape(points):
    """How a layout holds ``points``: None (no points), SPLICED (an array, its length free),
    or the number of points (a list: each number has its slot)."""
    if points is None:
        return None
    return SPLICED if isinstance(points, np.ndarray) and len(points) else len(points)


SPLICED = -1

#: Sentinels to find a slot's bytes in a template: the stamp (as runtime/cdr.py) and, per
#: slot j, the double with bit pattern _SENTINEL_BITS + j (tiny, unlikely in real data).
_SENTINEL_SEC, _SENTINEL_NSEC = 0x2A3B4C5D, 0x1A2B3C4D
_SENTINEL_BITS = 0x0123456700000000
_ONE = struct.pack("<I", 1)


def _sentinel(j: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", _SENTINEL_BITS + j))[0]


class _Layout:
    """One layout of :class:`SceneSerializer`: the template and where its numbers go."""

    def __init__(self, specs):
        slots = iter(range(1 << 20))
        probe_specs = []
        for s in specs:
            pos = None if s.position is None else [_sentinel(next(slots)), _sentinel(next(slots))]
            shape = _shape(s.points)
            if shape is None:
                pts = None
            else:  # a spliced array gets one point to find its place by
                pts = [[_sentinel(next(slots)), _sentinel(next(slots))] for _ in range(1 if shape == SPLICED else shape)]
            probe_specs.append(s._replace(position=pos, points=pts))
        probe = encode(MarkerArray(markers=[_marker(s, _SENTINEL_SEC * NS_PER_S + _SENTINEL_NSEC)
                                            for s in probe_specs]))
        self.buf = bytearray(probe)

        def find(value) -> int:
            """The offset of ``value``'s float64 in the template, which holds it once."""
            b = struct.pack("<d", value)
            off = probe.find(b)
            if off < 0 or probe.find(b, off + 1) >= 0 or (off - 4) % 8:
                raise ValueError("SceneSerializer: a sentinel is not found exactly once in the template")
            return off

        stamp = struct.pack("<iI", _SENTINEL_SEC, _SENTINEL_NSEC)
        secs = [i for i in range(len(probe)) if probe.startswith(stamp, i)]
        if len(secs) != len(specs) or any(i % 4 for i in secs):
            raise ValueError("SceneSerializer: one stamp per marker expected in the template")
        # Stamps are 4-aligned and doubles 8-aligned in the CDR payload (after 4 bytes of
        # encapsulation): numpy views of the buffer write them all at once.
        self._u32 = np.frombuffer(self.buf, dtype="<u4", count=len(probe) // 4)
        self._f64 = np.frombuffer(self.buf, dtype="<f8", offset=4, count=(len(probe) - 4) // 8)
        self._sec = np.array(secs, dtype=np.intp) // 4
        self._nsec = self._sec + 1
        slot_offsets, cuts = [], []
        for s, p in zip(specs, probe_specs):
            if p.position is not None:
                slot_offsets += [find(v) for v in p.position]
            if _shape(s.points) == SPLICED:
                o = find(p.points[0][0])
                # the sequence length is 4-aligned before the first point, padded to 8 if need be
                c = o - 4 if probe[o - 4:o] == _ONE else o - 8
                if probe[c:c + 4] != _ONE:
                    raise ValueError("SceneSerializer: a points sequence without its length")
                cuts.append((c, o - c - 4, o + 24))
            elif p.points:
                slot_offsets += [find(v) for xy in p.points for v in xy]
        self._slots = (np.array(slot_offsets, dtype=np.intp) - 4) // 8
        # The bytes around the spliced sequences, as views of buf (the numbers written into
        # buf show through them).
        view = memoryview(self.buf)
        self._pieces, prev = [], 0
        for c, pad, end in cuts:
            self._pieces.append((view[prev:c], b"\x00" * pad))
            prev = end
        self._last = view[prev:]

    def pack(self, specs, stamp_ns: int) -> bytes:
        sec, nsec = divmod(int(stamp_ns), NS_PER_S)
        self._u32[self._sec] = sec & 0xFFFFFFFF  # int32 sec, two's complement
        self._u32[self._nsec] = nsec
        values, spliced = [], []
        for s in specs:
            if s.position is not None:
                values += s.position
            if s.points is not None:
                if isinstance(s.points, np.ndarray) and len(s.points):
                    spliced.append(s.points)
                else:
                    for xy in s.points:
                        values += xy
        self._f64[self._slots] = values
        out = []
        for (piece, pad), pts in zip(self._pieces, spliced):
            xyz = np.zeros((len(pts), 3))
            xyz[:, :2] = pts
            out += (piece, struct.pack("<I", len(pts)), pad, xyz.tobytes())
        out.append(self._last)
        return b"".join(out)
