"""Property-based fuzzing of the nodes' input callbacks, called directly in this process.

The real plant and controller nodes are built once for the module (rclpy initialised on a
ROS_DOMAIN_ID of its own, loopback discovery); no message crosses DDS: each example hands
bytes or a message straight to the callback a subscription would call (plant
``on_command_raw`` and ``on_multiarray``; controller ``on_state_raw``, ``on_wrench_raw``
and, through ``windows.defer``, ``on_trajectory`` and ``on_force_ref``), and the parameter
validation is driven through ``set_parameters``.

The property, for random bytes, mutated valid messages and well-formed messages carrying
hostile values: the callback never raises, and it does exactly one of two things, as an
independent oracle over the decoded message says: takes the input (it is then held, and
with the right values), or rejects it and counts it in the node's ``rejected`` counter
under a reason. The controller's documented no-ops (the newest state or wrench offered
again, an empty reference window) count as neither.

Some of the controller's rules are about time: a state or wrench stamped more than
graph.state_timeout ahead of the present is refused, and so is a reference window wholly
at or before the newest tick computed or starting more than graph.reference_horizon plus
one graph.reference_period ahead. The present is the wall clock's tick (never behind the
newest tick computed), read by the oracles just before and just after the callback: an
example whose verdict differs between the two readings (its stamp on the boundary at the
instant the node read) is discarded. Some stamps are drawn relative to the present, so
those boundaries are exercised wherever the run's clock is.

A test marked xfail(strict) is a bug in the node modules, with its minimal failing
example; when it is fixed the test passes and the marker must go.
"""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import assume, event, example, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message

from dualarm_ros.runtime.cdr import encode
from dualarm_ros.runtime.stamps import duration_to_ns, set_stamp, stamp_to_ns
from dualarm_sim.names import internal_force_names, joint_names
from dualarm_sim.ticks import tick_of
from dualarm_sim.simulation.inputs import StreamedReference
from dualarm_sim.params.scenario import load_scenario

from test_fuzz import FIELDS, PHYSICAL, floats, mutated, nsec32, sec32

DT_NS = 1_000_000  # the paper scenario's control period
#: Plant time 0 for both nodes, on the wall clock: a stamp near it is on time.
EPOCH = time.time_ns() // DT_NS * DT_NS
NAMES = joint_names(2)
F_NAMES = internal_force_names(2)
NODE_EXAMPLES = settings(max_examples=100)
TICK_EXAMPLES = settings(max_examples=40)  # each computes a control tick


@pytest.fixture(scope="module")
def nodes(ros_domain_module):
    """The plant and the controller of the paper scenario, wall clock, epoch EPOCH."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_DOMAIN_ID", str(ros_domain_module))
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        mp.delenv("ROS_STATIC_PEERS", raising=False)
        import rclpy

        from dualarm_ros.nodes.controller import ControllerNode
        from dualarm_ros.nodes.plant import PlantNode

        rclpy.init(args=["--ros-args", "--log-level", "error", "-p", f"epoch_ns:={EPOCH}"],
                   domain_id=ros_domain_module)
        try:
            plant, ctrl = PlantNode(), ControllerNode()
            assert plant.epoch_ns == ctrl.epoch_ns == EPOCH and ctrl.dt_ns == DT_NS and ctrl.scenario.graph == _GRAPH
            yield plant, ctrl
            plant.destroy_node()
            ctrl.destroy_node()
        finally:
            rclpy.try_shutdown()


@pytest.fixture(scope="module")
def plant(nodes):
    return nodes[0]


@pytest.fixture(scope="module")
def ctrl(nodes):
    return nodes[1]


# Stamps: near the ticks that matter (on either side of a rounding boundary), or anywhere.
def near_ticks(lo: int, hi: int):
    return st.tuples(st.integers(lo, hi), st.sampled_from([0, 1, -1, DT_NS // 2, DT_NS // 2 + 1, -DT_NS // 2]))


@st.composite
def stamp_ns(draw, lo=-15, hi=5):
    """A stamp (ns) a builtin_interfaces/Time can hold: near ticks lo..hi, or any."""
    if draw(st.booleans()):
        k, jitter = draw(near_ticks(lo, hi))
        ns = EPOCH + k * DT_NS + jitter
    else:
        ns = draw(sec32) * 1_000_000_000 + draw(nsec32)
    sec = ns // 1_000_000_000
    assume(-2**31 <= sec < 2**31)
    return ns


NAME = st.sampled_from(joint_names(3) + ["arm1_joint", "ARM1_JOINT1", "", "arm1_joint1\u00e9"])
NAME_LISTS = st.one_of(st.permutations(NAMES), st.just(NAMES), st.lists(NAME, max_size=6),
                       st.lists(st.text(max_size=8), max_size=5))


def _values(draw, n: int, sane=(-50.0, 50.0), hostile: bool = True):
    """n numbers: mostly ordinary, sometimes hostile; sometimes of another length (not
    ``hostile``: n ordinary ones)."""
    ordinary = st.floats(*sane)
    if not hostile:
        return [draw(ordinary) for _ in range(n)]
    if draw(st.integers(0, 4)) == 0:
        n = draw(st.integers(0, 7))
    return [draw(st.one_of(ordinary, ordinary, ordinary, floats)) for _ in range(n)]


def _permutation_of(names, expected) -> bool:
    return len(names) == len(expected) and sorted(names) == sorted(expected)


def _finite(vals) -> bool:
    return all(math.isfinite(v) for v in vals)


def _ticks(seconds: float) -> int:
    """A duration of the schema (s) in control periods, rounded up, in integers."""
    return -(-round(seconds * 1e9) // DT_NS)


def now_tick() -> int:
    return tick_of(time.time_ns(), EPOCH, DT_NS)


def judged(ctrl, oracle, call) -> list:
    """Run ``call`` between two readings of the controller's present (the wall clock's tick,
    never behind its newest tick computed) and return the verdicts ``oracle(present)`` gives
    at them: one, or two when the present moved on during the call (then the node may have
    judged by either). Never an ``assume``: what Hypothesis draws must not hang on the clock."""
    k_done = ctrl.k_done
    before = max(now_tick(), k_done)
    call()
    after = max(now_tick(), k_done)
    return [oracle(before)] if after == before else [oracle(before), oracle(after)]


def fed(ctrl, data: bytes, msg_type, expect, call):
    """``(the message rclpy decodes from data or None, the oracle's verdict)`` of feeding
    ``data`` to the controller by ``call`` (:func:`judged`, ``expect(ctrl, msg, present)``
    the oracle): a refused one (None) is counted once, a taken one not at all. Where the
    present moved on during the call, the count tells which of the oracle's two verdicts
    the node reached, and that one must be among them."""
    try:
        msg = deserialize_message(data, msg_type)
    except Exception:  # rclpy cannot decode it: the node must refuse it too
        msg = None
    rejected = ctrl.rejected.total
    verdicts = judged(ctrl, lambda present: None if msg is None else expect(ctrl, msg, present), call)
    refused = ctrl.rejected.total - rejected
    assert refused in (0, 1), f"one message counted as {refused} rejections"
    want = None if refused else next((v for v in verdicts if v is not None), "refused")
    assert want in verdicts, f"the node {'refused' if refused else 'took'} it; the oracle says {verdicts}"
    return msg, want


def restamp_near_present(msg, shift) -> None:
    """With ``shift`` (ticks, jitter ns) set the stamp that far from the present."""
    if shift is not None:
        set_stamp(msg.header.stamp, EPOCH + (now_tick() + shift[0]) * DT_NS + shift[1])


_GRAPH = load_scenario("paper").graph  # the nodes' scenario
#: How far ahead of the present the controller takes a stamp (states, wrenches) and the
#: start of a reference window (ticks).
BOUNDS = (_ticks(_GRAPH.state_timeout), _ticks(_GRAPH.reference_horizon) + _ticks(_GRAPH.reference_period))
#: Stamps near the present (ticks from it, jitter ns), on either side of the bounds, or
#: None: left as drawn.
NEAR_PRESENT = st.one_of(st.none(), near_ticks(-100, 300),
                         st.tuples(st.sampled_from(BOUNDS), st.integers(-2, 2)).map(sum)
                         .flatmap(lambda k: near_ticks(k, k)))


# ==================================================================== the plant
@st.composite
def command_message(draw):
    from sensor_msgs.msg import JointState

    names = list(draw(NAME_LISTS))
    msg = JointState(name=names, effort=_values(draw, len(names)))
    set_stamp(msg.header.stamp, draw(stamp_ns()))
    if draw(st.integers(0, 5)) == 0:
        msg.position = _values(draw, len(names))
    return msg


def expect_command(plant, msg) -> tuple | None:
    """The oracle: the (tick, taus) the plant must hold for this command, or None to reject.

    Valid: the plant's joint names, each once, with as many finite efforts within
    graph.max_command_torque; stamped at a tick not after the plant's current tick, not
    older than the watchdog allows, and not older than the command held.
    """
    names, efforts = list(msg.name), list(msg.effort)
    if not (_permutation_of(names, NAMES) and len(set(names)) == len(NAMES) and len(efforts) == len(names)):
        return None
    if not (_finite(efforts) and all(abs(e) <= plant.max_tau for e in efforts)):
        return None
    k = tick_of(stamp_to_ns(msg.header.stamp), plant.epoch_ns, plant.dt_ns)
    if k > plant.k or k < plant.k - plant.watchdog.timeout_steps:
        return None
    if plant.cmd is not None and k < plant.cmd[0]:
        return None
    by_name = dict(zip(names, efforts))
    vals = [by_name[n] for n in NAMES]
    return k, [(vals[0], vals[1]), (vals[2], vals[3])]


def check_command(plant, data: bytes) -> None:
    """Feed ``data`` to on_command_raw: taken exactly as the oracle says, or counted."""
    from sensor_msgs.msg import JointState

    try:
        want = expect_command(plant, deserialize_message(data, JointState))
    except Exception:  # rclpy cannot decode it: the plant must not take it either
        want = None
    accepted, rejected = plant.accepted, plant.rejected.total
    plant.on_command_raw(data)
    if want is None:
        assert (plant.accepted, plant.rejected.total) == (accepted, rejected + 1)
    else:
        assert (plant.accepted, plant.rejected.total) == (accepted + 1, rejected)
        assert plant.cmd == want


@NODE_EXAMPLES
@given(msg=command_message(), held=st.booleans())
@example(msg=None, held=False)
def test_plant_takes_a_valid_command_and_counts_any_other(plant, msg, held):
    from sensor_msgs.msg import JointState

    if msg is None:  # the controller's own command, on time
        msg = JointState(name=NAMES, effort=[1.0, -2.0, 3.0, -4.0])
        set_stamp(msg.header.stamp, EPOCH)
    if not held:
        plant.cmd = None
    check_command(plant, encode(msg))


@NODE_EXAMPLES
@given(effort=st.lists(st.one_of(st.floats(-1e4, 1e4), floats), min_size=4, max_size=4),
       k=near_ticks(-15, 5), data=st.data())
def test_plant_fast_path_and_mutated_commands(plant, effort, k, data):
    """The controller's own layout (read in place) with any numbers, then mutated."""
    plant.cmd = None
    raw = plant.cmd_tpl.pack({"stamp": EPOCH + k[0] * DT_NS + k[1]}, {"effort": effort})
    check_command(plant, raw)
    plant.cmd = None
    check_command(plant, data.draw(mutated(raw)))


@NODE_EXAMPLES
@given(raw=st.binary(max_size=300))
def test_plant_random_bytes_are_counted(plant, raw):
    check_command(plant, raw)


@NODE_EXAMPLES
@given(data=st.data())
def test_plant_multiarray_commands(plant, data):
    from std_msgs.msg import Float64MultiArray

    vals = _values(data.draw, 4)
    ok = len(vals) == 4 and _finite(vals) and all(abs(v) <= plant.max_tau for v in vals)
    accepted, rejected = plant.accepted, plant.rejected.total
    plant.on_multiarray(Float64MultiArray(data=vals))
    assert (plant.accepted - accepted, plant.rejected.total - rejected) == ((1, 0) if ok else (0, 1))
    if ok:
        assert plant.cmd == (plant.k, [(vals[0], vals[1]), (vals[2], vals[3])])


# =============================================================== the controller
@st.composite
def state_message(draw, names=NAME_LISTS):
    from sensor_msgs.msg import JointState

    names = list(draw(names))
    hostile = draw(st.booleans())  # or only the names and the stamp may be wrong
    msg = JointState(name=names, position=_values(draw, len(names), hostile=hostile),
                     velocity=_values(draw, len(names), hostile=hostile), effort=_values(draw, len(names)))
    set_stamp(msg.header.stamp, draw(stamp_ns(-5, 100)))
    return msg


def expect_state(ctrl, msg, present: int):
    """The oracle: the (tick, positions, velocities) the controller must store, or None.

    Valid: the controller's joint names, each once, with as many finite positions and
    velocities (efforts are not used), stamped at a tick >= 0 and at most
    graph.state_timeout ahead of the present tick.
    """
    names = list(msg.name)
    if not (_permutation_of(names, NAMES) and len(set(names)) == len(NAMES)
            and len(msg.position) == len(msg.velocity) == len(names)):
        return None
    if not (_finite(msg.position) and _finite(msg.velocity)):
        return None
    k = tick_of(stamp_to_ns(msg.header.stamp), ctrl.epoch_ns, ctrl.dt_ns)
    if k < 0 or k > present + _ticks(ctrl.scenario.graph.state_timeout):
        return None
    pos, vel = dict(zip(names, msg.position)), dict(zip(names, msg.velocity))
    return k, [(pos[NAMES[2 * i]], pos[NAMES[2 * i + 1]]) for i in range(2)], \
        [(vel[NAMES[2 * i]], vel[NAMES[2 * i + 1]]) for i in range(2)]


def check_state(ctrl, data: bytes) -> None:
    from sensor_msgs.msg import JointState

    ctrl.inputs.reset()  # each example on its own: no state held
    ctrl.pending = None  # no tick waiting: storing is all a state does
    _, want = fed(ctrl, data, JointState, expect_state, lambda: ctrl.on_state_raw(data))
    if want is None:
        assert ctrl.inputs.newest_state is None
    else:
        k, qs, qds = want
        got_k, (got_qs, got_qds, _) = ctrl.inputs.newest_state
        assert (got_k, [tuple(q) for q in got_qs], [tuple(q) for q in got_qds]) == (k, qs, qds)


@NODE_EXAMPLES
@given(msg=state_message(), shift=NEAR_PRESENT)
def test_controller_stores_a_valid_state_and_counts_any_other(ctrl, msg, shift):
    restamp_near_present(msg, shift)
    check_state(ctrl, encode(msg))


@NODE_EXAMPLES
@given(msg=state_message(st.just(NAMES)), shift=NEAR_PRESENT, data=st.data())
def test_controller_fast_path_and_mutated_states(ctrl, msg, shift, data):
    restamp_near_present(msg, shift)
    raw = encode(msg)
    check_state(ctrl, raw)
    check_state(ctrl, data.draw(mutated(raw)))


@NODE_EXAMPLES
@given(raw=st.binary(max_size=300))
def test_controller_random_state_bytes_are_counted(ctrl, raw):
    check_state(ctrl, raw)


def test_controller_ignores_the_newest_state_offered_again(ctrl):
    """The lockstep start offers state 0 until answered: not an error, not counted."""
    from sensor_msgs.msg import JointState

    ctrl.inputs.reset()
    ctrl.pending = None
    msg = JointState(name=NAMES, position=[0.5] * 4, velocity=[0.0] * 4, effort=[0.0] * 4)
    set_stamp(msg.header.stamp, EPOCH)
    rejected = ctrl.rejected.total
    ctrl.on_state_raw(encode(msg))
    ctrl.on_state_raw(encode(msg))
    assert ctrl.rejected.total == rejected and ctrl.inputs.newest_state[0] == 0


@NODE_EXAMPLES
@given(msg=state_message(st.permutations(NAMES + NAMES).map(lambda n: n[:4])))
@example(msg=None)
def test_controller_refuses_duplicate_joint_names(ctrl, msg):
    """Found by the fuzzing: [arm1_joint1, arm1_joint1, arm2_joint1, arm2_joint2] was
    stored, with arm1_joint2 silently 0.0."""
    from sensor_msgs.msg import JointState

    minimal = msg is None
    if minimal:
        msg = JointState(name=[NAMES[0], NAMES[0], NAMES[2], NAMES[3]], position=[0.5, 1.0, 2.5, -1.0],
                         velocity=[0.0] * 4, effort=[0.0] * 4)
        set_stamp(msg.header.stamp, EPOCH)
    assume(len(set(msg.name)) < len(msg.name))
    ctrl.inputs.reset()
    ctrl.pending = None
    rejected = ctrl.rejected.total
    duplicates = ctrl.rejected.get("duplicate joint name in joint_states", 0)
    ctrl.on_state_raw(encode(msg))
    assert ctrl.rejected.total == rejected + 1 and ctrl.inputs.newest_state is None
    if minimal:  # nothing else wrong with it
        assert ctrl.rejected["duplicate joint name in joint_states"] == duplicates + 1


@pytest.mark.parametrize("stream", ["joint_states", "wrench"])
def test_controller_refuses_stamps_from_the_future(ctrl, stream):
    """Found by the fuzzing: one sample stamped a day ahead, once taken, made every on-time
    one after it 'stale'."""
    ahead = EPOCH + 86_400 * 1_000_000_000
    ctrl.inputs.reset()
    ctrl.pending = None
    if stream == "joint_states":
        def send(ns):
            ctrl.on_state_raw(ctrl.js_tpl.pack({"stamp": ns}, {"position": (0.5, 1.0, 2.5, -1.0),
                                                               "velocity": (0.0,) * 4, "effort": (0.0,) * 4}))
    else:
        def send(ns):
            ctrl.on_wrench_raw(0, ctrl.w_tpl.pack({"stamp": ns}, {"fx": 1.0, "fy": 9.8}))
    rejected = ctrl.rejected.total
    send(ahead)
    send(EPOCH + 5 * DT_NS)  # on time
    if stream == "wrench":
        ctrl.on_wrench_raw(1, ctrl.w_tpl.pack({"stamp": EPOCH + 5 * DT_NS}, {"fx": -1.0, "fy": 9.8}))
        taken = ctrl.inputs.newest_wrench == 5
    else:
        taken = ctrl.inputs.newest_state is not None and ctrl.inputs.newest_state[0] == 5
    assert taken, "the on-time sample after one stamped a day ahead was refused as stale"
    assert ctrl.rejected.total == rejected + 1, "the sample a day ahead was not counted"
    assert ctrl.rejected[f"future stamp in {stream}"] >= 1


def test_lockstep_bounds_stamps_by_the_newest_state_and_the_wall_time_since(ctrl):
    """In lockstep the plant steps once per command, or on its own at about real time: a
    state far beyond the newest is refused, one after as much wall time as it is ahead is
    taken (a stream that moved on while the controller was stopped), and before any state
    nothing bounds the first."""
    def send(k):
        ctrl.on_state_raw(ctrl.js_tpl.pack({"stamp": EPOCH + k * DT_NS}, {
            "position": (0.5, 1.0, 2.5, -1.0), "velocity": (0.0,) * 4, "effort": (0.0,) * 4}))

    ahead = _ticks(ctrl.scenario.graph.state_timeout)
    ctrl.inputs.reset()
    ctrl.pending = None
    lockstep, ctrl.lockstep = ctrl.lockstep, True
    try:
        rejected = ctrl.rejected.total
        send(100_000)  # nothing held: the start, or a controller restarted mid-run
        assert ctrl.inputs.newest_state[0] == 100_000 and ctrl.rejected.total == rejected
        send(100_000 + 5000)  # 5 s ahead, at once
        assert ctrl.inputs.newest_state[0] == 100_000 and ctrl.rejected.total == rejected + 1
        send(100_000 + ahead)  # within graph.state_timeout: taken
        assert ctrl.inputs.newest_state[0] == 100_000 + ahead
        ctrl.state_rx_ns -= 5 * 1_000_000_000  # as if it came 5 s ago
        send(100_000 + ahead + 5000)
        assert ctrl.inputs.newest_state[0] == 100_000 + ahead + 5000
        assert ctrl.rejected.total == rejected + 1
    finally:
        ctrl.lockstep = lockstep
        ctrl.inputs.reset()


# ---------------------------------------------------------------- wrenches
@st.composite
def wrench_message(draw):
    from geometry_msgs.msg import WrenchStamped

    msg = WrenchStamped()
    msg.header.frame_id = draw(st.sampled_from(["world", "", "arm1_tool"]))
    f = msg.wrench.force
    f.x, f.y, f.z = (draw(st.one_of(st.floats(-100, 100), floats)) for _ in range(3))
    msg.wrench.torque.x = draw(floats)
    set_stamp(msg.header.stamp, draw(stamp_ns(-5, 100)))
    return msg


def expect_wrench(ctrl, msg, present: int):
    """The oracle: the tick of the sample to take, or None. Valid: a finite force, stamped
    at most graph.state_timeout ahead of the present tick (any tick before it)."""
    f = msg.wrench.force
    k = tick_of(stamp_to_ns(msg.header.stamp), EPOCH, DT_NS)
    if not _finite((f.x, f.y, f.z)) or k > present + _ticks(ctrl.scenario.graph.state_timeout):
        return None
    return k


def check_wrench(ctrl, arm: int, data: bytes) -> None:
    """A taken sample completes the row of its tick with the other arm's (so the buffer
    shows it); a refused one is counted."""
    from geometry_msgs.msg import WrenchStamped

    ctrl.inputs.reset()
    ctrl.pending = None
    msg, want = fed(ctrl, data, WrenchStamped, expect_wrench, lambda: ctrl.on_wrench_raw(arm, data))
    if want is None:
        return
    other = WrenchStamped()
    other.header.stamp = msg.header.stamp
    ctrl.on_wrench_raw(1 - arm, encode(other))
    assert ctrl.inputs.newest_wrench == want
    if want >= -1:  # the first tick a lookup can pair with (the arms at rest before t = 0)
        assert ctrl.inputs.wrench_for(want + 1)[arm] == (msg.wrench.force.x, msg.wrench.force.y)


@NODE_EXAMPLES
@given(msg=wrench_message(), arm=st.integers(0, 1), shift=NEAR_PRESENT, data=st.data())
def test_controller_wrench_taken_or_counted(ctrl, msg, arm, shift, data):
    restamp_near_present(msg, shift)
    raw = encode(msg)
    check_wrench(ctrl, arm, raw)
    check_wrench(ctrl, arm, data.draw(mutated(raw)))
    check_wrench(ctrl, arm, data.draw(st.binary(max_size=120)))


# ------------------------------------------------------------ reference windows
@st.composite
def window(draw, force: bool):
    """A reference window (JointTrajectory) as the reference node sends it (only its
    stamp and ticks drawn), or one with hostile names, lengths, values or times (negative,
    off the grid, out of order)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    names = F_NAMES if force else ["object_x", "object_y"]
    hostile = draw(st.booleans())
    msg = JointTrajectory(joint_names=draw(st.one_of(st.just(names), st.just(names), st.lists(NAME, max_size=5),
                                                     st.permutations(names))) if hostile else names)
    set_stamp(msg.header.stamp, draw(st.one_of(st.just(EPOCH), stamp_ns(-3000, 3000))))
    first = draw(st.integers(-50, 300))
    n = draw(st.integers(0, 6))
    order = list(range(n))
    if hostile and draw(st.integers(0, 3)) == 0:
        order = draw(st.permutations(order))
    for j in order:
        ns = (first + j) * DT_NS
        if hostile and draw(st.integers(0, 9)) == 0:
            ns = draw(st.one_of(st.integers(-10**12, 10**12), st.sampled_from([ns + 1, ns - DT_NS // 2, -1])))
        p = JointTrajectoryPoint()
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(ns, 1_000_000_000)
        assume(-2**31 <= p.time_from_start.sec < 2**31)
        if force:
            p.effort = _values(draw, len(F_NAMES), hostile=hostile)
        else:
            p.positions, p.velocities, p.accelerations = (_values(draw, 2, hostile=hostile) for _ in range(3))
        msg.points.append(p)
    return msg


def _window_in_time(ctrl, first: int, last: int, present: int) -> bool:
    """A window's ticks not all at or before the newest tick computed, and its first no
    more than graph.reference_horizon plus one graph.reference_period ahead of the present."""
    g = ctrl.scenario.graph
    return last > ctrl.k_done and first <= present + _ticks(g.reference_horizon) + _ticks(g.reference_period)


def expect_trajectory(ctrl, msg, present: int):
    """The oracle: (first tick, knots) to hold, "empty" for a window with no points, or
    None to reject. Valid: names object_x, object_y; per point two finite positions,
    velocities and accelerations; times on the control grid, consecutive ticks, in time
    (:func:`_window_in_time`)."""
    if list(msg.joint_names) != ["object_x", "object_y"]:
        return None
    if not msg.points:
        return "empty"
    base = stamp_to_ns(msg.header.stamp) - ctrl.epoch_ns
    ticks, knots = [], []
    for p in msg.points:
        arrays = (list(p.positions), list(p.velocities), list(p.accelerations))
        if any(len(a) != 2 or not _finite(a) for a in arrays):
            return None
        idx, rem = divmod(base + duration_to_ns(p.time_from_start), ctrl.dt_ns)
        if rem:
            return None
        ticks.append(idx)
        knots.append(tuple(tuple(a) for a in arrays))
    if ticks != list(range(ticks[0], ticks[0] + len(ticks))):
        return None
    if not _window_in_time(ctrl, ticks[0], ticks[-1], present):
        return None
    return ticks[0], knots


def expect_force(ctrl, msg, present: int):
    """The oracle: the last F_Id point's (tick, values), "empty", or None to reject.
    Valid: the arms' internal-force names in order; per point 2k finite efforts; the
    points' ticks strictly rising (each holds until the next), the window in time
    (:func:`_window_in_time`)."""
    if list(msg.joint_names) != F_NAMES:
        return None
    if not msg.points:
        return "empty"
    if any(len(p.effort) != len(F_NAMES) or not _finite(p.effort) for p in msg.points):
        return None
    base = stamp_to_ns(msg.header.stamp) - ctrl.epoch_ns
    ticks = [(base + duration_to_ns(p.time_from_start)) // ctrl.dt_ns for p in msg.points]
    if any(b <= a for a, b in zip(ticks, ticks[1:])):
        return None
    if not _window_in_time(ctrl, ticks[0], ticks[-1], present):
        return None
    return ticks[-1], tuple(msg.points[-1].effort)


def check_window(ctrl, data: bytes, force: bool) -> None:
    """Feed ``data`` as a reference window, decoded the node's way (``windows.defer``, idle work)."""
    from trajectory_msgs.msg import JointTrajectory

    ctrl.reference = ctrl.windows.reference = StreamedReference(ctrl.dt)  # each example on its own
    _, want = fed(ctrl, data, JointTrajectory, expect_force if force else expect_trajectory,
                  lambda: ctrl.windows.defer(data, ctrl.windows.on_force_ref if force else ctrl.windows.on_trajectory))
    assert not ctrl.idle.jobs  # not spun by the loop: idle work runs at once
    if want is None:
        assert not ctrl.reference.force and ctrl.reference.trajectory.first is None
        return
    if want == "empty":
        assert not ctrl.reference.force and ctrl.reference.trajectory.first is None
    elif force:
        assert ctrl.reference.force[-1][1] == want[1]
    else:
        assert (ctrl.reference.trajectory.first, ctrl.reference.trajectory.knots) == want


@NODE_EXAMPLES
@given(force=st.booleans(), k_done=st.integers(-1, 300), shift=NEAR_PRESENT, data=st.data())
def test_reference_window_taken_or_counted(ctrl, force, k_done, shift, data):
    """With the newest tick computed anywhere the windows' ticks fall, and the stamp
    sometimes near the present."""
    msg = data.draw(window(force))
    restamp_near_present(msg, shift)
    raw = encode(msg)
    k_done, ctrl.k_done = ctrl.k_done, k_done
    try:
        check_window(ctrl, raw, force)
        check_window(ctrl, data.draw(mutated(raw)), force)
    finally:
        ctrl.k_done = k_done


@NODE_EXAMPLES
@given(force=st.booleans(), raw=st.binary(max_size=300))
def test_reference_window_random_bytes_are_counted(ctrl, force, raw):
    check_window(ctrl, raw, force)


def _trajectory_bytes(first: int, n: int, stamp: int = EPOCH, x_d=(0.8, 0.8)) -> bytes:
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=["object_x", "object_y"])
    set_stamp(msg.header.stamp, stamp)
    for j in range(n):
        p = JointTrajectoryPoint(positions=list(x_d), velocities=[0.0, 0.0], accelerations=[0.0, 0.0])
        p.time_from_start.sec, p.time_from_start.nanosec = divmod((first + j) * DT_NS, 1_000_000_000)
        msg.points.append(p)
    return encode(msg)


def _force_bytes(points, stamp: int = EPOCH) -> bytes:
    """An internal-force window: ``points`` (tick, F_Id)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=F_NAMES)
    set_stamp(msg.header.stamp, stamp)
    for tick, F in points:
        p = JointTrajectoryPoint(effort=list(F))
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(tick * DT_NS, 1_000_000_000)
        msg.points.append(p)
    return encode(msg)


@pytest.mark.parametrize("where", ["past", "future"])
@pytest.mark.parametrize("force", [False, True], ids=["trajectory", "internal_force"])
def test_a_stale_or_far_reference_window_is_refused_and_keeps_the_held_one(ctrl, where, force):
    """Found by the fuzzing (the trajectory, 100000 ticks either side): merged, such a
    window dropped the knots held for the ticks to come."""
    A, B = (5.0, 5.0, -5.0, -5.0), (7.0, 7.0, -7.0, -7.0)
    ctrl.reference = ctrl.windows.reference = StreamedReference(ctrl.dt)
    ctrl.windows.defer(_trajectory_bytes(0, 300), ctrl.windows.on_trajectory)  # ticks 0-299 held
    ctrl.windows.defer(_force_bytes([(0, A)]), ctrl.windows.on_force_ref)     # F_Id = A from tick 0
    k_done, ctrl.k_done = ctrl.k_done, 100
    try:
        first = -100_000 if where == "past" else max(now_tick(), 100) + 100_000
        rejected = ctrl.rejected.total
        if force:
            ctrl.windows.defer(_force_bytes([(first, B)]), ctrl.windows.on_force_ref)
        else:
            ctrl.windows.defer(_trajectory_bytes(first, 20), ctrl.windows.on_trajectory)
        assert ctrl.reference.trajectory.covers(0.2), "the window held for ticks 100-299 was dropped"
        assert ctrl.reference.internal_force(0.2) == A
        assert ctrl.rejected.total == rejected + 1
        assert ctrl.rejected["stale reference window" if where == "past" else "reference window too far ahead"] >= 1
    finally:
        ctrl.k_done = k_done


def test_a_reference_window_as_the_reference_node_sends_it_is_taken(ctrl):
    """The bounds leave the reference's own windows alone: the first one (ticks 0 to the
    horizon, before any tick is computed), and one starting a horizon and a period ahead."""
    g = ctrl.scenario.graph
    horizon, period = _ticks(g.reference_horizon), _ticks(g.reference_period)
    ctrl.reference = ctrl.windows.reference = StreamedReference(ctrl.dt)
    k_done, ctrl.k_done = ctrl.k_done, -1
    try:
        rejected = ctrl.rejected.total
        ctrl.windows.defer(_trajectory_bytes(0, horizon + 1), ctrl.windows.on_trajectory)
        assert ctrl.reference.trajectory.first == 0
        ahead = now_tick() + horizon + period  # the bound itself (the node reads the clock later)
        ctrl.windows.defer(_trajectory_bytes(ahead, period), ctrl.windows.on_trajectory)
        ctrl.windows.defer(_force_bytes([(ahead, (5.0, 5.0, -5.0, -5.0))]), ctrl.windows.on_force_ref)
        assert ctrl.reference.trajectory.first == ahead and ctrl.reference.force[-1][0] == ahead
        assert ctrl.rejected.total == rejected
    finally:
        ctrl.k_done = k_done


class _FrozenClock:
    """The controller module's ``time`` with the wall clock stopped at ``ns``."""

    def __init__(self, ns: int):
        self.ns = ns

    def time_ns(self) -> int:
        return self.ns

    def __getattr__(self, name):
        return getattr(time, name)


def test_the_time_bounds_are_exact(ctrl, monkeypatch):
    """With the clock stopped at tick P: a state or wrench up to graph.state_timeout ahead
    is taken, one a tick later refused; a window may start up to graph.reference_horizon
    plus one graph.reference_period ahead and must reach past the newest tick computed;
    F_Id points at one tick are refused."""
    import dualarm_ros.nodes.controller as node_module
    import dualarm_ros.runtime.ticks as ticks_module

    g = ctrl.scenario.graph
    P, k_done = 5000, 100
    ahead, window_ahead = _ticks(g.state_timeout), _ticks(g.reference_horizon) + _ticks(g.reference_period)
    for module in (node_module, ticks_module):  # the node's clock and its tick policy's
        monkeypatch.setattr(module, "time", _FrozenClock(EPOCH + P * DT_NS))
    monkeypatch.setattr(ctrl, "k_done", k_done)
    monkeypatch.setattr(ctrl, "pending", None)
    A = (5.0, 5.0, -5.0, -5.0)

    def refused(send) -> bool:
        ctrl.inputs.reset()
        ctrl.reference = ctrl.windows.reference = StreamedReference(ctrl.dt)
        rejected = ctrl.rejected.total
        send()
        assert not ctrl.idle.jobs
        return ctrl.rejected.total == rejected + 1

    def state(k):
        return lambda: ctrl.on_state_raw(ctrl.js_tpl.pack({"stamp": EPOCH + k * DT_NS}, {
            "position": (0.5, 1.0, 2.5, -1.0), "velocity": (0.0,) * 4, "effort": (0.0,) * 4}))

    def wrench(k):
        return lambda: ctrl.on_wrench_raw(0, ctrl.w_tpl.pack({"stamp": EPOCH + k * DT_NS}, {"fx": 1.0, "fy": 9.8}))

    def trajectory(first, n=20):
        return lambda: ctrl.windows.defer(_trajectory_bytes(first, n), ctrl.windows.on_trajectory)

    def force(*ticks):
        return lambda: ctrl.windows.defer(_force_bytes([(k, A) for k in ticks]), ctrl.windows.on_force_ref)

    assert not refused(state(P + ahead)) and refused(state(P + ahead + 1))
    assert not refused(wrench(P + ahead)) and refused(wrench(P + ahead + 1))
    assert not refused(trajectory(P + window_ahead)) and refused(trajectory(P + window_ahead + 1))
    assert not refused(force(P + window_ahead)) and refused(force(P + window_ahead + 1))
    assert not refused(trajectory(k_done - 18)) and refused(trajectory(k_done - 19))  # last k_done + 1, k_done
    assert not refused(force(k_done - 5, k_done + 1)) and refused(force(k_done - 5, k_done))
    assert refused(force(k_done + 5, k_done + 5))
    # The present is never behind the newest tick computed (a plant clock a little ahead).
    ctrl.k_done = P + 30
    assert not refused(trajectory(P + 30 + window_ahead)) and refused(trajectory(P + 30 + window_ahead + 1))
    for reason, n in (("future stamp in joint_states", 1), ("future stamp in wrench", 1),
                      ("reference window too far ahead", 2), ("stale reference window", 2),
                      ("F_Id points out of time order", 1)):
        assert ctrl.rejected[reason] >= n, reason


def test_internal_force_points_out_of_order_are_refused(ctrl):
    """Found by the fuzzing: taken, [(10, A), (5, B)] made F_Id at tick 12 B, not A."""
    ctrl.reference = ctrl.windows.reference = StreamedReference(ctrl.dt)
    A, B = (5.0, 5.0, -5.0, -5.0), (7.0, 7.0, -7.0, -7.0)
    k_done, ctrl.k_done = ctrl.k_done, -1
    try:
        rejected = ctrl.rejected.total
        ctrl.windows.defer(_force_bytes([(10, A), (5, B)]), ctrl.windows.on_force_ref)  # B from tick 5, A from 10
        assert ctrl.rejected.total == rejected + 1 and not ctrl.reference.force
        assert ctrl.rejected["F_Id points out of time order"] >= 1
        ctrl.windows.defer(_force_bytes([(5, B), (10, A)]), ctrl.windows.on_force_ref)
        assert ctrl.reference.internal_force(0.012) == A and ctrl.reference.internal_force(0.007) == B
    finally:
        ctrl.k_done = k_done


# --------------------------------------------------- a state that computes a tick
def _ready_for_tick_1(ctrl) -> None:
    """Reference over ticks 0-299 (at rest where the object starts: the sliding phase, so
    the weights adapt), F_Id from tick 0, wrench row of tick 0, no state held, tick 1
    pending: the next state of tick 1 computes and publishes a command."""
    ctrl.reference = ctrl.windows.reference = StreamedReference(ctrl.dt)
    ctrl.k_done = -1  # first: windows at or before the newest tick computed are stale
    ctrl.windows.defer(_trajectory_bytes(0, 300, x_d=ctrl.scenario.initial.x), ctrl.windows.on_trajectory)
    ctrl.windows.defer(_force_bytes([(0, (5.0, 5.0, -5.0, -5.0))]), ctrl.windows.on_force_ref)
    ctrl.inputs.reset()
    for arm in (0, 1):
        ctrl.on_wrench_raw(arm, ctrl.w_tpl.pack({"stamp": EPOCH}, {"fx": 0.0, "fy": 9.8}))
    ctrl.pending = 1


def _grasp_joints(plant):
    qs, _ = plant.system.joint_state(plant.x, plant.xd)
    return [v for q in qs for v in q]


def compute_tick_1(ctrl, position, velocity) -> None:
    """Property: a state whose tick is pending computes a command or is counted."""
    _ready_for_tick_1(ctrl)
    commands, rejected = ctrl.commands, ctrl.rejected.total
    ctrl.on_state_raw(ctrl.js_tpl.pack({"stamp": EPOCH + DT_NS}, {
        "position": position, "velocity": velocity, "effort": (0.0,) * 4}))
    assert (ctrl.commands - commands) + (ctrl.rejected.total - rejected) == 1
    ctrl.pending = None


def last_command(ctrl) -> tuple:
    """The efforts of the newest command the controller published (its template's bytes)."""
    return ctrl.cmd_tpl.unpack(bytes(ctrl.cmd_tpl.buf))["effort"]


@TICK_EXAMPLES
@given(dq=st.lists(st.floats(-0.05, 0.05), min_size=4, max_size=4),
       qd=st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4))
def test_a_state_near_the_grasp_computes_a_finite_command(plant, ctrl, dq, qd):
    commands = ctrl.commands
    compute_tick_1(ctrl, [q + d for q, d in zip(_grasp_joints(plant), dq)], qd)
    assert ctrl.commands == commands + 1 and _finite(last_command(ctrl))


BIG = st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                st.sampled_from([1.7976931348623157e308, -1.7976931348623157e308, 1e300, 1e200, 5e-324]))


@TICK_EXAMPLES
@given(position=st.lists(BIG, min_size=4, max_size=4), velocity=st.lists(BIG, min_size=4, max_size=4))
@example(position=[-1e308] * 4, velocity=[0.0] * 4)
def test_a_huge_finite_state_computes_or_is_counted(ctrl, position, velocity):
    """Found by the fuzzing: q = -1e308 made q1 + q2 overflow and math.cos raise out of
    on_state_raw. Whatever the numbers, a command within graph.max_command_torque is
    published or the state is counted."""
    try:
        commands = ctrl.commands
        compute_tick_1(ctrl, position, velocity)
        if ctrl.commands > commands:
            cmd = last_command(ctrl)
            assert _finite(cmd) and max(map(abs, cmd)) <= ctrl.scenario.graph.max_command_torque, cmd
    finally:
        ctrl.ctrl.reset()


def _memory(ctrl):
    """The controller's memory, copied (adaptive weights, histories, estimates)."""
    import copy

    return copy.deepcopy(vars(ctrl.ctrl.state))


@TICK_EXAMPLES
@given(velocity=st.lists(BIG, min_size=4, max_size=4))
@example(velocity=[1e300, 0.0, 0.0, 0.0])
@example(velocity=[1e100, 0.0, 0.0, 0.0])  # finite torques and weights, all far out of range
def test_a_hostile_state_leaves_the_next_command_finite(plant, ctrl, velocity):
    """Found by the fuzzing: one joint rate of 1e300 rad/s turned the load observer's
    estimate NaN, and every command after it. Whatever one state does (computed, or
    refused: the controller's memory then as new), the next ordinary state gets a finite
    command."""
    try:
        ctrl.ctrl.reset()
        fresh, rejected = _memory(ctrl), ctrl.rejected.total
        compute_tick_1(ctrl, _grasp_joints(plant), velocity)
        if ctrl.rejected.total > rejected:
            assert _memory(ctrl) == fresh
        commands = ctrl.commands
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert ctrl.commands == commands + 1 and _finite(last_command(ctrl)), last_command(ctrl)
    finally:
        ctrl.ctrl.reset()


def test_an_update_stopped_part_way_leaves_a_memory_as_new(plant, ctrl, monkeypatch):
    """An arithmetic error after the weights and histories moved on: the state is counted
    as one the model cannot use and the memory starts again; the next tick commands."""
    real = ctrl.ctrl.update

    def broken(*args):
        real(*args)
        ctrl.ctrl.state.theta[0][0] = 1e9
        raise ValueError("math domain error")

    try:
        ctrl.ctrl.reset()
        fresh, n = _memory(ctrl), ctrl.rejected.get("state the model cannot use", 0)
        monkeypatch.setattr(ctrl.ctrl, "update", broken)
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert ctrl.rejected["state the model cannot use"] == n + 1 and _memory(ctrl) == fresh
        monkeypatch.undo()
        commands = ctrl.commands
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert ctrl.commands == commands + 1 and _finite(last_command(ctrl))
    finally:
        ctrl.ctrl.reset()


@pytest.mark.parametrize("tau", [1e4, -1e4, math.nextafter(1e4, math.inf), -math.nextafter(1e4, math.inf),
                                 -1e300, math.inf, math.nan])
def test_the_controller_publishes_a_torque_exactly_when_the_plant_would_take_it(plant, ctrl, monkeypatch, tau):
    """No command the plant would refuse (not finite, beyond graph.max_command_torque), and
    none it would take held back."""
    monkeypatch.setattr(ctrl.ctrl, "update", lambda *args: [(0.0, tau), (1.0, -1.0)])
    try:
        commands = ctrl.commands
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert (ctrl.commands == commands + 1) == (abs(tau) <= plant.max_tau)  # a NaN: neither
    finally:
        ctrl.ctrl.reset()


@pytest.mark.parametrize("weight, reason", [(math.nan, "non-finite torque computed"),
                                            (1e12, "torque out of range computed")])
def test_a_memory_the_plant_would_refuse_commands_from_is_reset(plant, ctrl, weight, reason):
    """Weights that make the torque non-finite or beyond graph.max_command_torque (the
    plant would refuse it): the tick is not published but counted, the memory starts
    again, and the next tick commands."""
    try:
        ctrl.ctrl.reset()
        fresh = _memory(ctrl)
        for row in ctrl.ctrl.state.theta:
            row[:] = [weight] * len(row)  # F_hat of that size
        commands, n = ctrl.commands, ctrl.rejected.get(reason, 0)
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert ctrl.commands == commands and ctrl.rejected[reason] == n + 1 and _memory(ctrl) == fresh
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert ctrl.commands == commands + 1 and _finite(last_command(ctrl))
    finally:
        ctrl.ctrl.reset()


# ---------------------------------------------------------- parameter changes
def _typed(spec, default):
    """Values of every ROS parameter type, and ones near what the schema allows."""
    near = []
    if spec.choices is not None:
        near.append(st.sampled_from(spec.choices))
    elif isinstance(default, bool):
        near.append(st.booleans())
    elif isinstance(default, (int, float)):
        lo = -1e6 if spec.lo is None else spec.lo
        hi = 1e6 if spec.hi is None else spec.hi
        near += [st.floats(lo, hi), st.sampled_from([lo, hi, math.nextafter(hi, math.inf), -0.0])]
    elif isinstance(default, tuple):
        near += [st.lists(st.floats(-1.0, 1.0), min_size=len(default), max_size=len(default)),
                 st.lists(st.floats(-1.0, 1.0), max_size=8)]
    other = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1), floats, st.text(max_size=10),
                      st.lists(floats, min_size=1, max_size=7), st.lists(st.integers(-5, 5), min_size=1, max_size=3),
                      st.lists(st.text(max_size=4), min_size=1, max_size=3))
    # one_of flattens nested one_of's: draw which kind first, so 2 in 3 are near.
    return st.integers(0, 2).flatmap(lambda i: st.one_of(*near) if near and i else other)


@st.composite
def parameter_change(draw):
    """Mostly the gains that may change while the node runs, sometimes any other."""
    fields = [f for f in FIELDS if f[0] != "arm"]
    live = [f for f in fields if f[0] in ("controller", "baseline")]
    section, _, name, spec, default = draw(st.sampled_from(live if draw(st.integers(0, 3)) else fields))
    return section, name, draw(_typed(spec, default))


def _as_declared(value, sent, declared):
    """The value and type the node judges: a whole number sent for a double is taken as that
    double (and an integral double for an integer, an integer list for a double list), as
    ``ros2 param set /controller controller.k_d 60`` expects."""
    from rclpy.parameter import Parameter

    T = Parameter.Type
    if declared == T.DOUBLE.value and sent == T.INTEGER:
        return float(value), T.DOUBLE
    if declared == T.INTEGER.value and sent == T.DOUBLE and float(value).is_integer() and -2**63 <= value < 2**63:
        return int(value), T.INTEGER
    if declared == T.DOUBLE_ARRAY.value and sent == T.INTEGER_ARRAY:
        return [float(v) for v in value], T.DOUBLE_ARRAY
    return value, sent


def _physical(full: str, v) -> bool:
    """Whether ``v`` lies within what physics and the docs allow ``full`` (test_fuzz.PHYSICAL)."""
    lo, lo_refused, hi, _why = PHYSICAL[full]
    return (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            and (v > lo or (v == lo and not lo_refused)) and (hi is None or v <= hi))


@NODE_EXAMPLES
@given(change=parameter_change())
@example(change=("controller", "fuzzy_centers", [-0.5, -0.3, -0.1, 0.0, 0.1, 0.3, 0.5]))  # IndexError next tick
def test_a_parameter_change_is_taken_whole_or_refused_by_name(plant, ctrl, change):
    """Through the node's set-parameters path (rclpy's checks, then the schema): refused
    with a reason naming the parameter, or taken by the scenario and the controller, and
    the next tick still computes."""
    from rclpy.parameter import Parameter

    section, name, value = change
    full = f"{section}.{name}"
    param = Parameter(full, value=value)
    before = ctrl.params.scenario
    declared = ctrl.describe_parameter(full)
    result = ctrl.set_parameters([param])[0]
    value, sent_type = _as_declared(value, param.type_, declared.type)
    if declared.read_only or sent_type.value != declared.type:
        event("refused by rclpy: read-only or another type")
        assert not result.successful
        assert ctrl.params.scenario == before
        return
    # The expected answer from facts written here, not from the schema: a value physics and
    # the docs forbid (test_fuzz.PHYSICAL) is refused, and so is a vector of another length
    # (it sizes the controller's state); inside those the schema may still be stricter.
    values = value if isinstance(value, list) else [value]
    forbidden = full in PHYSICAL and not all(_physical(full, v) for v in values)
    resized = isinstance(value, list) and len(value) != len(getattr(getattr(before, section), name))
    if forbidden or resized or not result.successful:
        event("refused: forbidden here" if forbidden or resized else "refused by the schema, stricter")
        why = PHYSICAL[full][3] if forbidden else "a vector keeps its length"
        assert not result.successful, f"{full} = {value!r} taken; {why}"
        assert full in result.reason, result.reason
        assert ctrl.params.scenario == before
        return
    event("taken")
    try:
        block = getattr(before, section).replace(**{name: value})  # the node took what the schema takes
        assert getattr(ctrl.params.scenario, section) == block
        assert ctrl.scenario == ctrl.params.scenario  # on_params ran
        assert ctrl.ctrl.params == ctrl.scenario.controller  # the paper's method: fuzzy_smc
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
    finally:  # back to the scenario's gains for the next example
        old = getattr(before, section)
        old_value = getattr(old, name)
        back = ctrl.set_parameters([Parameter(full, value=list(old_value) if isinstance(old_value, tuple)
                                              else old_value)])[0]
        assert back.successful, back.reason


# ------------------------------------------------------------ use_sim_time after start-up
@pytest.mark.parametrize("which", ["plant", "controller", "collector", "held"])
def test_use_sim_time_cannot_change_once_a_node_runs(nodes, tmp_path, which):
    """rclpy declares use_sim_time writable; switched mid-run on a sim-clock reference it
    moved the reference's time to the wall clock and one window grew to ~1.8e12 knots. Each
    node refuses it with the reason and keeps its clock; the same value is a no-op."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from dualarm_ros.nodes.collector import collector_node
    from dualarm_ros.runtime.parameters import hold_use_sim_time

    made = None
    if which == "collector":
        node = made = collector_node(tmp_path / "collected.npz")
    elif which == "held":  # the recorder's, run_all's monitor's and the Foxglove bridge's
        node = made = Node("held_use_sim_time")
        hold_use_sim_time(node)
    else:
        node = nodes[0] if which == "plant" else nodes[1]
    try:
        assert node.get_parameter("use_sim_time").value is False
        result = node.set_parameters([Parameter("use_sim_time", value=True)])[0]
        assert not result.successful
        assert result.reason == "use_sim_time = True: it cannot change while the node runs (allowed: False, as started)"
        assert node.get_parameter("use_sim_time").value is False
        assert node.set_parameters([Parameter("use_sim_time", value=False)])[0].successful
    finally:
        if made is not None:
            made.destroy_node()
