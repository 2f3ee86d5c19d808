"""Drawing: matplotlib's one set-up (:mod:`.plotting`), the paper's figures, the 3D scene, the animation.

Imports :mod:`dualarm_sim.analysis` and below; matplotlib only when a figure is drawn.
"""

from dualarm_sim.exports import lazy_exports

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "paper_figures": "figures",
    "Scene": "scene",
    "scene_at": "scene",
    "animate": "animation",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
