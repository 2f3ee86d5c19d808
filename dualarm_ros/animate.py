"""A recorded run as an animation: ``python -m dualarm_ros.analyze BAG --animate``.

The scenes are the library's (:func:`dualarm_sim.drawing.scene.scene_at`, drawn by
:func:`dualarm_sim.drawing.animation.animate`, the same drawing ``reproduce --animate`` uses), made
from the recorded ``/joint_states``, ``/arm<i>/wrench`` and reference. The geometry is the
scenario the plant ran (:func:`dualarm_sim.recordings.scenario.recorded_scenario` of
``/plant``: its declared parameters, else run_all's record, else ``--scenario``).
"""

from __future__ import annotations

import numpy as np

from dualarm_sim.recordings.scenario import recorded_scenario
from dualarm_sim.recordings.streams import streams


def scenes_of_bag(rec, arr, model, dt: float, idx) -> list:
    """Scenes at the analysed ticks ``arr.ticks[idx]`` (a :class:`~dualarm_sim.analysis.run_arrays.RunArrays`
    of ``rec``)."""
    from dualarm_sim.drawing.scene import scene_at

    k = model.k
    st = streams(rec, k, dt, rec.epoch_ns())
    out = []
    for j in idx:
        kk = int(arr.ticks[j])
        pos = st.position.get(kk)
        if pos is None:
            continue
        F = [st.wrench[i].get(kk) for i in range(k)]
        e_FI = arr.e_FI[j]
        F_Id = np.array([f for i in range(k) for f in F[i]]) - e_FI if all(F) else None
        s = scene_at(model, [(pos[2 * i], pos[2 * i + 1]) for i in range(k)], t=float(arr.t[j]),
                     forces=[c for f in F for c in f] if all(F) else None, F_Id=F_Id, x_d=arr.x_d[j])
        s.extras["e_FI"] = float(np.max(np.abs(e_FI)))
        out.append(s)
    return out


def animate_bag(rec, arr, dt: float, out_path, scenario_name: str = "paper") -> dict:
    """Write the animation of an analysed bag; returns :func:`dualarm_sim.drawing.animation.animate`'s figures."""
    from dualarm_sim.drawing.animation import animate, frame_indices
    from dualarm_sim.model.chain import MultiArmSystem
    from dualarm_sim.drawing.scene import object_box

    rs = recorded_scenario(rec, "/plant", scenario_name)
    sc = rs.scenario
    model = MultiArmSystem.from_scenario(sc, compiled=False)
    idx = frame_indices(arr.size, dt)
    scenes = scenes_of_bag(rec, arr, model, dt, idx)
    if not scenes:
        raise ValueError("no analysed tick has a recorded /joint_states message to draw")
    path = np.asarray(arr.x_d)[:: max(1, int(round(0.02 / dt)))]
    c = sc.controller
    title = (f"scenario {rs.name}{'; ' + ', '.join(rs.overrides) if rs.overrides else ''}; Λ = {c.lambda_:g}, "
             f"k_d = {c.k_d:g}, K_I = {c.K_I:g}; {rec.clock()} clock")
    figures = animate([("recorded run", scenes)], object_box(sc), out_path, path=path, suptitle=title)
    figures["scenario"] = rs.source
    return figures
