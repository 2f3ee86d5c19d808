"""What the viz node publishes, without a graph: the scene's bytes and the drawn reference.

The node serializes each scene from a template (:class:`SceneSerializer`) instead of
building message objects, and keeps the drawn path as windows arrive
(:class:`DrawnReference`) instead of recomputing it from every knot. Both must give what
the plain forms give: the bytes of ``scene_markers(...)``, and the path of every knot kept.
"""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from dualarm_ros.nodes.markers import SceneSerializer, scene_markers
from dualarm_ros.nodes.viz import PATH_EVERY_TICKS, DrawnReference
from dualarm_ros.runtime.cdr import encode
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.drawing.scene import object_box, scene_at


def _scene(model, rng, forces=True, F_Id=True, x_d=True):
    qs = [arm.ik(1.0 + arm.rx + 0.05 * rng.normal(), 1.0 + arm.ry + 0.05 * rng.normal()) for arm in model.arms]
    k = model.k
    return scene_at(model, qs, t=float(rng.uniform(0, 30)),
                    forces=rng.normal(0, 10, 2 * k) if forces else None,
                    F_Id=rng.normal(0, 5, 2 * k) if F_Id else None,
                    x_d=rng.normal(1, 0.1, 2) if x_d else None)


def test_serialized_scene_is_the_scene_markers_bytes(any_k):
    model = MultiArmSystem.from_scenario(any_k, compiled=False)
    box = object_box(any_k)
    serializer = SceneSerializer(box)
    rng = np.random.default_rng(7)
    for n in range(60):
        scene = _scene(model, rng, forces=n % 5 != 0, F_Id=n % 3 != 0, x_d=n % 4 != 1)
        path = None if n % 6 == 0 else rng.normal(1, 0.2, ((0, 1, 2, 3, 325)[n % 5], 2))
        stamp = int(rng.integers(0, 2**31)) * 10**9 + int(rng.integers(0, 10**9))
        data = serializer.serialize(scene, stamp, path)
        assert data == encode(scene_markers(scene, box, stamp, path)), n
    assert 1 < len(serializer._layouts) <= 16  # one template per layout, reused


def test_serialized_scene_decodes_to_the_cell(paper):
    """Known answers through rclpy's decoding: the object where the joints put it, F_Id of
    the scenario drawn 0.02 m per N, one stamp on every marker, the path point for point."""
    model = MultiArmSystem.from_scenario(paper, compiled=False)
    qs = [arm.ik(1.0 + arm.rx, 1.0 + arm.ry) for arm in model.arms]
    scene = scene_at(model, qs, forces=[1.0, 2.0, -1.0, -2.0], F_Id=paper.reference.F_Id, x_d=(1.0, 1.01))
    path = np.column_stack([np.linspace(0.8, 1.0, 40), np.linspace(0.8, 1.0, 40)])
    stamp = 1_798_000_000_123_456_789
    serializer = SceneSerializer(object_box(paper))
    serializer.serialize(scene, 5, None)  # another layout first: templates do not leak into each other
    msg = deserialize_message(serializer.serialize(scene, stamp, path), MarkerArray)
    by = {(m.ns, m.id): m for m in msg.markers}
    assert {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msg.markers} == {stamp}
    assert (by[("object", 0)].pose.position.x, by[("object", 0)].pose.position.y) == pytest.approx((1.0, 1.0))
    f = by[("F_Id", 0)].points
    assert (f[1].x - f[0].x, f[1].y - f[0].y) == pytest.approx((0.1, 0.1))  # (5, 5) N
    assert by[("F_Id", 0)].type == Marker.ARROW and by[("F_Id", 0)].color.a == pytest.approx(0.35)
    assert [(p.x, p.y, p.z) for p in by[("reference path", 0)].points] == [(x, y, 0.0) for x, y in path]
    assert (by[("x_d", 0)].pose.position.x, by[("x_d", 0)].pose.position.y) == (1.0, 1.01)


def _plain_reference_at(x_d: dict, tick: int, behind: int):
    """The drawn reference as first written: drop the knots more than ``behind`` ticks
    before ``tick``, then the path is every PATH_EVERY_TICKS-th knot left, in tick order."""
    got = x_d.get(tick)
    for old in [t for t in x_d if t < tick - behind]:
        del x_d[old]
    ticks = sorted(t for t in x_d if t % PATH_EVERY_TICKS == 0)
    return got, (np.array([x_d[t] for t in ticks]) if len(ticks) > 1 else None)


@pytest.mark.parametrize("seed", range(6))
def test_drawn_reference_is_the_path_of_every_knot_kept(seed):
    """Windows in order (the reference node's), with now and then one that restates ticks
    already held, one that comes late from the past, or a jump ahead; scenes 33 ticks apart."""
    rng = np.random.default_rng(seed)
    behind = 630
    drawn, plain = DrawnReference(behind, PATH_EVERY_TICKS), {}
    first, tick = int(rng.integers(-50, 50)), 0
    for n in range(400):
        size = 200 if n == 0 else int(rng.integers(1, 40))
        start = first
        roll = rng.random()
        if roll < 0.05:
            start = first - int(rng.integers(1, 300))   # restates (or comes from the past)
        elif roll < 0.07:
            start = first + int(rng.integers(1, 2000))  # a gap
        xs = [(float(v), float(-v)) for v in rng.normal(size=size)]
        drawn.add(start, xs)
        plain.update({start + j: x for j, x in enumerate(xs)})
        first = max(first, start + size)
        if rng.random() < 0.6:
            tick += int(rng.integers(0, 67))
            want_x, want_path = _plain_reference_at(plain, tick, behind)
            got_x, got_path = drawn.at(tick)
            assert got_x == want_x
            if want_path is None:
                assert got_path is None
            else:
                assert np.array_equal(got_path, want_path)
            assert drawn.x_d == plain
