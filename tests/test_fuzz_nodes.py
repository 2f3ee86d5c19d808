"""Property-based fuzzing of the nodes' input callbacks, called directly in this process.

The real plant and controller nodes are built once for the module (rclpy initialised on a
ROS_DOMAIN_ID of its own, loopback discovery); no message crosses DDS: each example hands
bytes or a message straight to the callback a subscription would call (plant
``on_command_raw`` and ``on_multiarray``; controller ``on_state_raw``, ``on_wrench_raw``
and, through ``_defer``, ``on_trajectory`` and ``on_force_ref``), and the parameter
validation is driven through ``set_parameters``.

The property, for random bytes, mutated valid messages and well-formed messages carrying
hostile values: the callback never raises, and it does exactly one of two things, as an
independent oracle over the decoded message says: takes the input (it is then held, and
with the right values), or rejects it and counts it in the node's ``rejected`` counter
under a reason. The controller's documented no-ops (the newest state or wrench offered
again, an empty reference window) count as neither.

Tests marked xfail(strict) are bugs in the node modules, each with its minimal failing
example; when one is fixed the test passes and the marker must go.
"""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import assume, event, example, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message

from dualarm_ros.runtime.cdr import encode
from dualarm_ros.runtime.stamps import duration_to_ns, set_stamp, stamp_to_ns, tick_of
from dualarm_ros.runtime.topics import internal_force_names, joint_names
from dualarm_sim.errors import ParameterError
from dualarm_sim.inputs import StreamedReference

from test_fuzz import FIELDS, floats, mutated, nsec32, sec32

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
            assert plant.epoch_ns == ctrl.epoch_ns == EPOCH and ctrl.dt_ns == DT_NS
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


def _values(draw, n: int, sane=(-50.0, 50.0)):
    """n numbers: mostly ordinary, sometimes hostile; sometimes of another length."""
    if draw(st.integers(0, 4)) == 0:
        n = draw(st.integers(0, 7))
    ordinary = st.floats(*sane)
    return [draw(st.one_of(ordinary, ordinary, ordinary, floats)) for _ in range(n)]


def _permutation_of(names, expected) -> bool:
    return len(names) == len(expected) and sorted(names) == sorted(expected)


def _finite(vals) -> bool:
    return all(math.isfinite(v) for v in vals)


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
    msg = JointState(name=names, position=_values(draw, len(names)), velocity=_values(draw, len(names)),
                     effort=_values(draw, len(names)))
    set_stamp(msg.header.stamp, draw(stamp_ns(-5, 100)))
    return msg


def expect_state(ctrl, msg):
    """The oracle: the (tick, positions, velocities) the controller must store, or None.

    Valid: the controller's joint names, each once, with as many finite positions and
    velocities (efforts are not used), stamped at a tick >= 0.
    """
    names = list(msg.name)
    if not (_permutation_of(names, NAMES) and len(set(names)) == len(NAMES)
            and len(msg.position) == len(msg.velocity) == len(names)):
        return None
    if not (_finite(msg.position) and _finite(msg.velocity)):
        return None
    k = tick_of(stamp_to_ns(msg.header.stamp), ctrl.epoch_ns, ctrl.dt_ns)
    if k < 0:
        return None
    pos, vel = dict(zip(names, msg.position)), dict(zip(names, msg.velocity))
    return k, [(pos[NAMES[2 * i]], pos[NAMES[2 * i + 1]]) for i in range(2)], \
        [(vel[NAMES[2 * i]], vel[NAMES[2 * i + 1]]) for i in range(2)]


def check_state(ctrl, data: bytes) -> None:
    from sensor_msgs.msg import JointState

    ctrl.inputs.reset()  # each example on its own: no state held
    ctrl.pending = None  # no tick waiting: storing is all a state does
    try:
        msg = deserialize_message(data, JointState)
    except Exception:
        msg = None
    # Known names with one twice: test_controller_refuses_duplicate_joint_names' (xfail) business.
    assume(msg is None or not (len(msg.name) == len(NAMES) > len(set(msg.name)) and set(msg.name) <= set(NAMES)))
    want = None if msg is None else expect_state(ctrl, msg)
    rejected = ctrl.rejected.total
    ctrl.on_state_raw(data)
    if want is None:
        assert ctrl.rejected.total == rejected + 1 and ctrl.inputs.newest_state is None
    else:
        assert ctrl.rejected.total == rejected
        k, qs, qds = want
        got_k, (got_qs, got_qds, _) = ctrl.inputs.newest_state
        assert (got_k, [tuple(q) for q in got_qs], [tuple(q) for q in got_qds]) == (k, qs, qds)


@NODE_EXAMPLES
@given(msg=state_message())
def test_controller_stores_a_valid_state_and_counts_any_other(ctrl, msg):
    check_state(ctrl, encode(msg))


@NODE_EXAMPLES
@given(msg=state_message(st.just(NAMES)), data=st.data())
def test_controller_fast_path_and_mutated_states(ctrl, msg, data):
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


@pytest.mark.xfail(strict=True, reason="controller.on_state does not check for duplicate joint names: "
                   "['arm1_joint1', 'arm1_joint1', 'arm2_joint1', 'arm2_joint2'] is stored, arm1_joint2 := 0.0")
@NODE_EXAMPLES
@given(msg=state_message(st.permutations(NAMES + NAMES).map(lambda n: n[:4])))
@example(msg=None)
def test_controller_refuses_duplicate_joint_names(ctrl, msg):
    from sensor_msgs.msg import JointState

    if msg is None:
        msg = JointState(name=[NAMES[0], NAMES[0], NAMES[2], NAMES[3]], position=[0.5, 1.0, 2.5, -1.0],
                         velocity=[0.0] * 4, effort=[0.0] * 4)
        set_stamp(msg.header.stamp, EPOCH)
    assume(len(set(msg.name)) < len(msg.name))
    ctrl.inputs.reset()
    ctrl.pending = None
    rejected = ctrl.rejected.total
    ctrl.on_state_raw(encode(msg))
    assert ctrl.rejected.total == rejected + 1 and ctrl.inputs.newest_state is None


@pytest.mark.xfail(strict=True, reason="the controller takes a state or wrench stamped any time ahead; "
                   "one stamped a day ahead makes every on-time one after it 'stale'")
@pytest.mark.parametrize("stream", ["joint_states", "wrench"])
def test_controller_refuses_stamps_from_the_future(ctrl, stream):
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


def check_wrench(ctrl, arm: int, data: bytes) -> None:
    """A taken sample completes the row of its tick with the other arm's (so the buffer
    shows it); a refused one is counted."""
    from geometry_msgs.msg import WrenchStamped

    ctrl.inputs.reset()
    ctrl.pending = None
    try:
        msg = deserialize_message(data, WrenchStamped)
        f = msg.wrench.force
        want = tick_of(stamp_to_ns(msg.header.stamp), EPOCH, DT_NS) if _finite((f.x, f.y, f.z)) else None
    except Exception:
        msg = want = None
    rejected = ctrl.rejected.total
    ctrl.on_wrench_raw(arm, data)
    if want is None:
        assert ctrl.rejected.total == rejected + 1
        return
    assert ctrl.rejected.total == rejected
    other = WrenchStamped()
    other.header.stamp = msg.header.stamp
    ctrl.on_wrench_raw(1 - arm, encode(other))
    assert ctrl.inputs.newest_wrench == want
    if want >= -1:  # the first tick a lookup can pair with (the arms at rest before t = 0)
        assert ctrl.inputs.wrench_for(want + 1)[arm] == (msg.wrench.force.x, msg.wrench.force.y)


@NODE_EXAMPLES
@given(msg=wrench_message(), arm=st.integers(0, 1), data=st.data())
def test_controller_wrench_taken_or_counted(ctrl, msg, arm, data):
    raw = encode(msg)
    check_wrench(ctrl, arm, raw)
    check_wrench(ctrl, arm, data.draw(mutated(raw)))
    check_wrench(ctrl, arm, data.draw(st.binary(max_size=120)))


# ------------------------------------------------------------ reference windows
@st.composite
def window(draw, force: bool):
    """A reference window (JointTrajectory) as the reference node sends it, or one with
    hostile names, lengths, values or times (negative, off the grid, out of order)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    names = F_NAMES if force else ["object_x", "object_y"]
    msg = JointTrajectory(joint_names=draw(st.one_of(st.just(names), st.just(names), st.lists(NAME, max_size=5),
                                                     st.permutations(names))))
    set_stamp(msg.header.stamp, draw(st.one_of(st.just(EPOCH), stamp_ns(-3000, 3000))))
    first = draw(st.integers(-50, 300))
    n = draw(st.integers(0, 6))
    order = list(range(n))
    if draw(st.integers(0, 3)) == 0:
        order = draw(st.permutations(order))
    for j in order:
        ns = (first + j) * DT_NS
        if draw(st.integers(0, 9)) == 0:
            ns = draw(st.one_of(st.integers(-10**12, 10**12), st.sampled_from([ns + 1, ns - DT_NS // 2, -1])))
        p = JointTrajectoryPoint()
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(ns, 1_000_000_000)
        assume(-2**31 <= p.time_from_start.sec < 2**31)
        if force:
            p.effort = _values(draw, len(F_NAMES))
        else:
            p.positions, p.velocities, p.accelerations = (_values(draw, 2) for _ in range(3))
        msg.points.append(p)
    return msg


def expect_trajectory(ctrl, msg):
    """The oracle: (first tick, knots) to hold, "empty" for a window with no points, or
    None to reject. Valid: names object_x, object_y; per point two finite positions,
    velocities and accelerations; times on the control grid, consecutive ticks."""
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
    return ticks[0], knots


def expect_force(ctrl, msg):
    """The oracle: the last F_Id point's (tick, values), "empty", or None to reject.
    Valid: the arms' internal-force names in order; per point 2k finite efforts."""
    if list(msg.joint_names) != F_NAMES:
        return None
    if not msg.points:
        return "empty"
    if any(len(p.effort) != len(F_NAMES) or not _finite(p.effort) for p in msg.points):
        return None
    base = stamp_to_ns(msg.header.stamp) - ctrl.epoch_ns
    return (base + duration_to_ns(msg.points[-1].time_from_start)) // ctrl.dt_ns, tuple(msg.points[-1].effort)


def check_window(ctrl, data: bytes, force: bool) -> None:
    """Feed ``data`` as a reference window, decoded the node's way (``_defer``, idle work)."""
    from trajectory_msgs.msg import JointTrajectory

    ctrl.reference = StreamedReference(ctrl.dt)  # each example on its own
    try:
        msg = deserialize_message(data, JointTrajectory)
    except Exception:
        want = None
    else:
        want = (expect_force if force else expect_trajectory)(ctrl, msg)
    rejected = ctrl.rejected.total
    ctrl._defer(data, ctrl.on_force_ref if force else ctrl.on_trajectory)
    assert not ctrl.idle.jobs  # not spun by the loop: idle work runs at once
    if want is None:
        assert ctrl.rejected.total == rejected + 1
        assert not ctrl.reference.force and ctrl.reference.trajectory.first is None
        return
    assert ctrl.rejected.total == rejected
    if want == "empty":
        assert not ctrl.reference.force and ctrl.reference.trajectory.first is None
    elif force:
        assert ctrl.reference.force[-1][1] == want[1]
    else:
        assert (ctrl.reference.trajectory.first, ctrl.reference.trajectory.knots) == want


@NODE_EXAMPLES
@given(force=st.booleans(), data=st.data())
def test_reference_window_taken_or_counted(ctrl, force, data):
    msg = data.draw(window(force))
    raw = encode(msg)
    check_window(ctrl, raw, force)
    check_window(ctrl, data.draw(mutated(raw)), force)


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


@pytest.mark.xfail(strict=True, reason="on_trajectory takes a window wholly in the past or far ahead of "
                   "the ticks computed, and SampledTrajectory.add_window then drops the knots held")
@pytest.mark.parametrize("first", [-100_000, 100_000], ids=["past", "future"])
def test_a_stale_or_far_reference_window_is_refused_and_keeps_the_held_one(ctrl, first):
    ctrl.reference = StreamedReference(ctrl.dt)
    ctrl._defer(_trajectory_bytes(0, 300), ctrl.on_trajectory)  # ticks 0-299 held
    k_done, ctrl.k_done = ctrl.k_done, 100
    try:
        rejected = ctrl.rejected.total
        ctrl._defer(_trajectory_bytes(first, 20), ctrl.on_trajectory)
        assert ctrl.reference.trajectory.covers(0.2), "the window held for ticks 100-299 was dropped"
        assert ctrl.rejected.total == rejected + 1
    finally:
        ctrl.k_done = k_done


@pytest.mark.xfail(strict=True, reason="on_force_ref takes F_Id points out of time order; "
                   "StreamedReference.internal_force then answers with the wrong point")
def test_internal_force_points_out_of_order_are_refused(ctrl):
    ctrl.reference = StreamedReference(ctrl.dt)
    A, B = (5.0, 5.0, -5.0, -5.0), (7.0, 7.0, -7.0, -7.0)
    rejected = ctrl.rejected.total
    ctrl._defer(_force_bytes([(10, A), (5, B)]), ctrl.on_force_ref)  # B from tick 5, A from 10
    taken = ctrl.rejected.total == rejected
    assert not taken or ctrl.reference.internal_force(0.012) == A, \
        f"F_Id at tick 12 is {ctrl.reference.internal_force(0.012)}, not the newer point's {A}"


# --------------------------------------------------- a state that computes a tick
def _ready_for_tick_1(ctrl) -> None:
    """Reference over ticks 0-299 (at rest where the object starts: the sliding phase, so
    the weights adapt), F_Id from tick 0, wrench row of tick 0, no state held, tick 1
    pending: the next state of tick 1 computes and publishes a command."""
    ctrl.reference = StreamedReference(ctrl.dt)
    ctrl._defer(_trajectory_bytes(0, 300, x_d=ctrl.scenario.initial.x), ctrl.on_trajectory)
    ctrl._defer(_force_bytes([(0, (5.0, 5.0, -5.0, -5.0))]), ctrl.on_force_ref)
    ctrl.inputs.reset()
    ctrl.k_done = -1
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


@pytest.mark.xfail(strict=True, reason="a finite but huge joint state raises out of on_state_raw: "
                   "q1 + q2 overflows to -inf and math.cos raises ValueError in arm.terms; "
                   "ControllerNode._safe_compute catches DualarmError only")
@TICK_EXAMPLES
@given(position=st.lists(BIG, min_size=4, max_size=4), velocity=st.lists(BIG, min_size=4, max_size=4))
@example(position=[-1e308] * 4, velocity=[0.0] * 4)
def test_a_huge_finite_state_computes_or_is_counted(ctrl, position, velocity):
    try:
        compute_tick_1(ctrl, position, velocity)
    finally:
        ctrl.ctrl.reset()


@pytest.mark.xfail(strict=True, reason="one finite state with a huge joint rate (1e300 rad/s) turns the "
                   "load observer's estimate into NaN: every command after it is NaN, for good")
@TICK_EXAMPLES
@given(velocity=st.lists(BIG, min_size=4, max_size=4))
@example(velocity=[1e300, 0.0, 0.0, 0.0])
def test_a_hostile_state_leaves_the_next_command_finite(plant, ctrl, velocity):
    """Whatever one state does (computed or refused), the next ordinary state gets a
    finite command."""
    try:
        compute_tick_1(ctrl, _grasp_joints(plant), velocity)
        compute_tick_1(ctrl, _grasp_joints(plant), [0.0] * 4)
        assert _finite(last_command(ctrl)), last_command(ctrl)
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
    if declared.read_only or param.type_.value != declared.type:
        event("refused by rclpy: read-only or another type")
        assert not result.successful
        assert ctrl.params.scenario == before
        return
    try:
        block = getattr(before, section).replace(**{name: value})
        # ... and a vector keeps its length while the node runs (it sizes the controller's state)
        valid = not isinstance(value, list) or len(value) == len(getattr(getattr(before, section), name))
    except ParameterError:
        valid = False
    if not valid:
        event("refused by the schema")
        assert not result.successful and full in result.reason, result.reason
        assert ctrl.params.scenario == before
        return
    event("taken")
    try:
        assert result.successful, result.reason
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
