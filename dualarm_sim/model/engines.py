"""The plant ``plant.engine`` names: :func:`make_plant` (above :mod:`.plant`, the interface,
and each engine's module).
"""

from __future__ import annotations

from dualarm_sim.errors import DualarmError
from dualarm_sim.model.chain import MultiArmSystem
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.model.plant import AnalyticPlant, mujoco_module


def make_plant(sc: Scenario, system: MultiArmSystem | None = None):
    """The plant ``sc.plant.engine`` names, at the scenario's initial state."""
    if sc.plant.engine == "mujoco":
        mujoco_module()  # one line naming the extra when MuJoCo is not installed
        from dualarm_sim.model.mujoco import MujocoPlant

        return MujocoPlant(sc)
    return AnalyticPlant(sc, system)


def engine_error(sc: Scenario) -> str | None:
    """Why the plant of ``sc`` cannot be built (one line: MuJoCo missing, a user's MJCF
    refused, its initial state out of reach), or None: what a launcher checks before start.
    The analytic engine is not built here (its node reports its own start-up errors)."""
    if sc.plant.engine == "analytic":
        return None
    try:
        make_plant(sc)
    except DualarmError as err:
        return str(err)
    return None
