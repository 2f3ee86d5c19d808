"""A recording's streams on the control ticks, and the run's arrays made from them.

The graph's streams, as the nodes publish them (``docs/topics.md``): ``/joint_states`` and
``/object/state`` (plant, one a tick), ``/arm<i>/wrench`` (plant, the wrench sample of
each arm), ``/joint_commands`` (controller, stamped with the state it answers),
``/controller/state`` (its measured internal-force error e_FI among other entries), and the
reference's windows (``/reference/trajectory``: knots of x_d; ``/reference/internal_force``:
the knots where F_Id changes). Each message is put on the tick its stamp names
(:func:`dualarm_sim.ticks.tick_of`), and every vector is read by its entries' names
(:mod:`dualarm_sim.names`), so the order a publisher chose does not matter; a message whose
names are not the k arms' is counted in ``skipped`` and left out.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from dualarm_sim.names import e_FI_names, joint_names
from dualarm_sim.analysis.run_arrays import RunArrays
from dualarm_sim.ticks import step_ns, tick_of
from dualarm_sim.recordings.cdr import stamp_ns

STATES, OBJECT, COMMANDS, CONTROLLER_STATE = "/joint_states", "/object/state", "/joint_commands", "/controller/state"
TRAJECTORY, INTERNAL_FORCE = "/reference/trajectory", "/reference/internal_force"
_WRENCH = re.compile(r"^/arm(\d+)/wrench$")


def wrench_topic(i: int) -> str:
    """The wrench stream of arm ``i`` (0-based): ``/arm<i+1>/wrench``."""
    return f"/arm{i + 1}/wrench"


def arms_recorded(rec) -> int:
    """How many arms' wrench streams the recording holds."""
    return len([t for t in rec.messages if _WRENCH.match(t)])


@dataclass
class Streams:
    """The streams of a recording by control tick (k arms, period ``dt``, plant time 0 at
    ``epoch_ns``); joint vectors flat in :func:`~dualarm_sim.names.joint_names` order."""

    k: int
    dt: float
    epoch_ns: int
    position: dict = field(default_factory=dict)   # tick -> joint angles (2k,)
    velocity: dict = field(default_factory=dict)   # tick -> joint rates (2k,)
    x: dict = field(default_factory=dict)          # tick -> object position (2,)
    x_d: dict = field(default_factory=dict)        # tick -> reference knot (2,)
    F_Id: list = field(default_factory=list)       # [(tick, F_Id (2k,))], where it changes, in tick order
    wrench: list = field(default_factory=list)     # per arm: tick -> (fx, fy)
    commands: dict = field(default_factory=dict)   # tick -> torques (2k,)
    e_FI: dict = field(default_factory=dict)       # tick -> the controller's measured e_FI (2k,)
    skipped: int = 0

    def rows(self) -> dict:
        """tick -> the wrench row ``[(fx, fy) per arm]``, for the ticks every arm has a sample of."""
        first, *others = self.wrench or [{}]
        return {k: [arm[k] for arm in self.wrench] for k in first if all(k in arm for arm in others)}

    def F_Id_at(self, ticks) -> np.ndarray:
        """F_Id at each of ``ticks`` (sorted): the knot in force (piecewise constant); NaN before the first."""
        knots = [k for k, _ in self.F_Id]
        out = np.full((len(ticks), 2 * self.k), np.nan)
        for row, kk in enumerate(ticks):
            j = int(np.searchsorted(knots, kk, side="right")) - 1
            if j >= 0:
                out[row] = self.F_Id[j][1]
        return out


def _ordered(names, values, order: dict):
    """``values`` put in the order of ``order`` (name -> index) by ``names``; None if the
    names are not exactly those of ``order``."""
    if len(names) != len(order) or set(names) != order.keys() or len(values) != len(order):
        return None
    out = [0.0] * len(order)
    for n, v in zip(names, values):
        out[order[n]] = v
    return out


def streams(rec, k: int, dt: float, epoch_ns: int) -> Streams:
    """The streams of ``rec`` (a :class:`~dualarm_sim.recordings.reader.Recording`) by tick."""
    dt_ns = step_ns(dt)
    st = Streams(k, dt, epoch_ns, wrench=[{} for _ in range(k)])

    def tick(m) -> int:
        return tick_of(stamp_ns(m["header"]["stamp"]), epoch_ns, dt_ns)

    order = {n: i for i, n in enumerate(joint_names(k))}
    for _log, _pub, _seq, m in rec.of(STATES):
        p, v = _ordered(m["name"], m["position"], order), _ordered(m["name"], m["velocity"], order)
        if p is None or v is None:
            st.skipped += 1
            continue
        st.position[tick(m)], st.velocity[tick(m)] = p, v
    for _log, _pub, _seq, m in rec.of(COMMANDS):
        tau = _ordered(m["name"], m["effort"], order)
        if tau is None:
            st.skipped += 1
            continue
        st.commands[tick(m)] = tau
    want = e_FI_names(k)
    for _log, _pub, _seq, m in rec.of(CONTROLLER_STATE):
        idx = {n: i for i, n in enumerate(m["name"])}
        if all(n in idx for n in want) and len(m["position"]) == len(m["name"]):
            st.e_FI[tick(m)] = [m["position"][idx[n]] for n in want]
    for _log, _pub, _seq, m in rec.of(OBJECT):
        p = m["pose"]["pose"]["position"]
        st.x[tick(m)] = (p["x"], p["y"])
    for i in range(k):
        for _log, _pub, _seq, m in rec.of(wrench_topic(i)):
            f = m["wrench"]["force"]
            st.wrench[i][tick(m)] = (f["x"], f["y"])
    for _log, _pub, _seq, m in rec.of(TRAJECTORY):
        base = stamp_ns(m["header"]["stamp"])
        for p in m["points"]:
            st.x_d[tick_of(base + stamp_ns(p["time_from_start"]), epoch_ns, dt_ns)] = tuple(p["positions"])
    knots = {}
    for _log, _pub, _seq, m in rec.of(INTERNAL_FORCE):
        base = stamp_ns(m["header"]["stamp"])
        for p in m["points"]:
            if len(p["effort"]) == 2 * k:
                knots[tick_of(base + stamp_ns(p["time_from_start"]), epoch_ns, dt_ns)] = tuple(p["effort"])
    st.F_Id = sorted(knots.items())
    return st


def run_arrays(st: Streams) -> RunArrays:
    """The run's arrays on the ticks that have a state, a reference knot, a command and every
    arm's wrench sample, as :func:`dualarm_sim.simulation.simulator.simulate` lays them out: e = x - x_d,
    e_FI = F_I - F_Id with F_I by eq. (7) from that tick's wrench row."""
    from dualarm_sim.model.chain import MultiArmSystem

    rows = st.rows()
    ticks = sorted(set(st.x) & set(st.x_d) & set(st.commands) & set(rows)) if st.k else []
    n, k = len(ticks), st.k
    x = np.array([st.x[kk] for kk in ticks], dtype=float).reshape(n, 2)
    x_d = np.array([st.x_d[kk] for kk in ticks], dtype=float).reshape(n, 2)
    F_Id = st.F_Id_at(ticks)
    F_I = np.array([MultiArmSystem.internal_force(rows[kk]) for kk in ticks], dtype=float).reshape(n, 2 * k)
    return RunArrays(ticks=np.array(ticks, dtype=np.int64), t=np.array([kk * st.dt for kk in ticks]), e=x - x_d,
                     e_FI=F_I - F_Id, tau=np.array([st.commands[kk] for kk in ticks], dtype=float).reshape(n, k, 2),
                     x=x, x_d=x_d, F_Id=F_Id)


def bag_period(rec) -> float | None:
    """The control period (s): the median spacing of the ``/joint_states`` stamps, or None.

    The median, so that a lost message (a double spacing) does not move it; rounded to
    the nanosecond, as the stamps are.
    """
    stamps = sorted({stamp_ns(m["header"]["stamp"]) for _l, _p, _s, m in rec.of(STATES)})
    if len(stamps) < 2:
        return None
    return int(np.median(np.diff(stamps))) / 1e9
