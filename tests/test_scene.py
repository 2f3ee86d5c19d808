"""The drawn scene is the plant's geometry: forward kinematics of the joints, k arms."""

import numpy as np
import pytest

from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.drawing.scene import FORCE_SCALE_M_PER_N, arrow, object_box, scene_at
from dualarm_sim.model.sensing import object_state_from_joints
from dualarm_sim.simulation.simulator import simulate


@pytest.fixture(params=[2, 3], ids=["k2", "k3"])
def run(request, paper):
    from conftest import three_arm

    sc = paper if request.param == 2 else three_arm(paper)
    sc = sc.replace(sim=sc.sim.replace(duration=1.0))
    return sc, simulate(sc)


def test_scene_is_forward_kinematics_of_the_joints(run):
    sc, res = run
    model = MultiArmSystem.from_scenario(sc)
    for n in range(0, len(res.t), 97):
        q = res.q[n]
        qs = [tuple(qi) for qi in q]
        s = scene_at(model, qs, t=res.t[n], forces=res.F_e[n], x_d=res.x_d[n])
        # the object where the joints put it (as the controller measures it) and where the plant has it
        x_meas, _ = object_state_from_joints(model, qs, [(0.0, 0.0)] * sc.k)
        assert np.allclose(s.object_xy, x_meas, atol=1e-12)
        assert np.allclose(s.object_xy, res.x[n], atol=1e-9)
        for i, arm in enumerate(model.arms):
            l1, l2 = sc.arms[i].link_lengths
            assert np.isclose(np.hypot(*(s.elbows[i] - s.bases[i])), l1, atol=1e-12)
            assert np.isclose(np.hypot(*(s.tips[i] - s.elbows[i])), l2, atol=1e-12)
            assert np.allclose(s.bases[i], sc.arms[i].base)
        # a rigid grasp: every end effector on its grasp point
        assert np.allclose(s.tips, s.grasps, atol=1e-9)
        assert np.allclose(s.forces, res.F_e[n])


def test_object_box_spans_the_grasp_points(paper):
    from conftest import three_arm

    assert object_box(paper) == (0.4, 0.2)
    w, h = object_box(three_arm(paper))
    assert (w, h) == (0.4, 0.2)  # the third arm's grasp (0, -0.2) lies inside the span in x, on the edge in y


def test_force_arrow_scale_and_bad_sizes(paper):
    s, e = arrow((1.0, 1.0), (5.0, -10.0))
    assert np.allclose(e - s, (5.0 * FORCE_SCALE_M_PER_N, -10.0 * FORCE_SCALE_M_PER_N))
    model = MultiArmSystem.from_scenario(paper)
    with pytest.raises(ValueError, match="forces has 3 values; a scene of 2 arms needs 4"):
        scene_at(model, [(0.5, 1.0), (2.0, -1.0)], forces=[1.0, 2.0, 3.0])


def test_animation_of_an_offline_run(paper, tmp_path):
    """One drawing for every animation: a GIF with one frame per 0.1 s of plant time, the
    arms where the joints put them (frames differ as the object moves)."""
    pytest.importorskip("matplotlib")
    from PIL import Image

    from dualarm_sim.drawing.animation import animate, frame_indices, scenes_of_result

    sc = paper.replace(sim=paper.sim.replace(duration=1.0))
    res = simulate(sc)
    idx = frame_indices(res.t.size, sc.sim.dt)
    assert idx.tolist() == list(range(0, 1000, 100))
    scenes = scenes_of_result(res, MultiArmSystem.from_scenario(sc), idx)
    assert [s.t for s in scenes] == pytest.approx(res.t[idx])
    info = animate([("a", scenes), ("b", scenes)], object_box(sc), tmp_path / "a.gif", path=res.x_d[::20])
    assert info["frames"] == 10 and 0 < info["bytes"] < 5e6
    im = Image.open(tmp_path / "a.gif")
    assert im.n_frames == 10
    first = np.asarray(im.convert("RGB")).copy()
    im.seek(9)
    assert (np.asarray(im.convert("RGB")) != first).any()
    with pytest.raises(ValueError, match="same number of scenes"):
        animate([("a", scenes), ("b", scenes[:3])], object_box(sc), tmp_path / "b.gif")


def test_frame_indices_bound_the_frames():
    from dualarm_sim.drawing.animation import MAX_FRAMES, frame_indices

    assert frame_indices(0, 0.001).size == 0
    assert frame_indices(120_001, 0.001).size == MAX_FRAMES  # a 2 min run is thinned further
