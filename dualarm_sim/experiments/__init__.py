"""Experiments: the reproduction, its deviations, replays of recordings, cross-checks on
MuJoCo, and parameter studies (:mod:`dualarm_sim.experiments.study`).

Imports every layer below.
"""

from dualarm_sim.exports import public_api

public_api(globals(), {
    "replay": ("read_recording",),
})
