"""Drawing: matplotlib's one set-up (:mod:`.plotting`), the paper's figures, the 3D scene, the animation.

Imports :mod:`dualarm_sim.analysis` and below; matplotlib only when a figure is drawn.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "figures": ("paper_figures",),
    "scene": ("Scene", "scene_at"),
    "animation": ("animate",),
})
