"""``python -m dualarm_ros.topic``: its output, byte for byte, against stored goldens.

The files in ``tests/golden/topic_echo/`` are what the tool printed before it was
rewritten as a package (the single module ``dualarm_ros/topic.py`` of commit fb475a6,
whose echo output had been checked against a ROS 2 Jazzy ``ros2 topic echo``), for one
offline-built message per project topic plus a few types that exercise the rest of the
type strings (bounded sequences and strings, fixed arrays, octets, booleans, empty
messages).  The values are chosen to be awkward: ``1e-05``, ``-0.0``, ``nan``, ``inf``,
integers at the ends of their range, empty arrays, and strings that YAML must quote.

Each golden is the text ``echo`` writes for one message with one set of options
(``--no-arr``, ``--no-str``, ``--flow-style``, ``--truncate-length N`` /
``--full-length``, ``--field a.b``).  ``hz_reports.txt`` holds the ``hz`` reports for
a fixed sequence of arrival times, ``qos_choice.txt`` the QoS ``echo`` subscribes with
for publishers of mixed QoS.  No ROS graph is needed (rclpy is never initialised).

To rewrite the goldens after an intended change of format::

    python tests/test_topic_golden.py --write
"""

from __future__ import annotations

import doctest
import importlib
import io
import itertools
import math
import random
import re
import sys
from contextlib import redirect_stderr
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden" / "topic_echo"
HZ_GOLDEN = GOLDEN / "hz_reports.txt"
QOS_GOLDEN = GOLDEN / "qos_choice.txt"

JOINTS = [f"arm{i}_joint{j}" for i in (1, 2) for j in (1, 2)]
QUOTED = ["yes", ":", "", "null", "12", "1e-05", "a: b", "- x", "# c", "~", " lead",
          "two\nlines", "µs ≤ 1 °", "...", "on"]


# ----------------------------------------------------------------------- the messages
def _stamp(header, sec, nanosec, frame_id=""):
    header.stamp.sec, header.stamp.nanosec, header.frame_id = sec, nanosec, frame_id


def joint_states():
    from sensor_msgs.msg import JointState
    m = JointState(name=JOINTS)
    _stamp(m.header, 11, 292000000)
    m.position = [0.7420282581774988, -0.0, 1e-05, 3.141592653589793]
    m.velocity = [-0.2943455064207117, math.nan, math.inf, -math.inf]
    m.effort = [1.6245825566472583, 1e16, -6.535083332226954, 5e-324]
    return m


def arm1_wrench():
    from geometry_msgs.msg import WrenchStamped
    m = WrenchStamped()
    _stamp(m.header, 14, 89000000, "world")
    f, t = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z = 5.39775942444789, 14.395505630690387, 0.0
    t.x, t.y, t.z = -0.0, 1e-300, 123456789012345.0
    return m


def object_state():
    from nav_msgs.msg import Odometry
    m = Odometry(child_frame_id="object")
    _stamp(m.header, 19, 157000000, "world")
    m.pose.pose.position.x, m.pose.pose.position.y = 1.0859505802982274, 1.0859478777612566
    m.pose.pose.orientation.w = 1.0
    m.pose.covariance[0], m.pose.covariance[7], m.pose.covariance[35] = 1e-05, -0.0, 0.25
    m.twist.twist.linear.x = -0.2943455064207117
    m.twist.covariance[14], m.twist.covariance[21] = math.nan, math.inf
    return m


def joint_commands():
    from sensor_msgs.msg import JointState
    m = JointState(name=JOINTS, effort=[6.142323438789974, 24.437272455426566,
                                        -0.7970353929177758, -14.638324686401306])
    _stamp(m.header, 19, 825000000)
    return m


def effort_controller_commands():
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    m = Float64MultiArray(data=[1.6245825566472583, 24.893570478379093, -6.535083332226954, -0.0])
    m.layout.dim = [MultiArrayDimension(label="joints", size=4, stride=4294967295),
                    MultiArrayDimension(label="", size=0, stride=0)]
    m.layout.data_offset = 4294967295
    return m


CONTROLLER_STATE = ["e_x", "e_y", "s_x", "s_y", "F_hat_x", "F_hat_y", "tau_a_x", "tau_a_y",
                    "x_d", "y_d", "e_FI_arm1_fx", "e_FI_arm1_fy", "e_FI_arm2_fx", "e_FI_arm2_fy",
                    "tau_arm1_joint1", "tau_arm1_joint2", "tau_arm2_joint1", "tau_arm2_joint2",
                    "load_hat_x", "load_hat_y", "yes", "null"]


def controller_state():
    from sensor_msgs.msg import JointState
    m = JointState(name=CONTROLLER_STATE)
    _stamp(m.header, 23, 481000000)
    m.position = [1.3851278717780247e-05, -1.4290181342579977e-05, 0.000131224148522735,
                  36.677734775805, 0.9759453219957124, 0.564778525360457, -0.2327131194133678,
                  1e-05, 0.7757430385990715, 0.7757430385990715, 0.003742416948686156,
                  0.0047954682954785, -0.003742416948686156, -0.0047954682954785,
                  6.142323438789974, 24.437272455426566, -0.7970353929177758,
                  -14.638324686401306, 0.12991008034261858, 0.1299105264209019, 1e100, -1e-100]
    return m


def controller_state_long():
    """More than 128 elements and characters: what ``echo`` truncates by default."""
    from sensor_msgs.msg import JointState
    m = JointState(name=[f"n{i}" for i in range(130)])
    _stamp(m.header, 1, 2, "f" * 129)
    m.position = [i / 7.0 for i in range(200)]
    m.velocity = [0.5] * 128
    m.effort = [-1.0] * 129
    return m


def _point(k, *, effort_only=False):
    from trajectory_msgs.msg import JointTrajectoryPoint
    p = JointTrajectoryPoint()
    if effort_only:
        p.effort = [5.0, 5.0, -5.0, -5.0 - k]
    else:
        s = 0.7420282581774988 - 0.0002943164714950 * k
        p.positions, p.velocities = [s, s], [-0.2943455064207117, -0.0]
        p.accelerations = [0.05797174182250117, 1e-05 * k]
    p.time_from_start.sec, p.time_from_start.nanosec = 26 + k, 898000000 - k
    return p


def reference_trajectory():
    from trajectory_msgs.msg import JointTrajectory
    m = JointTrajectory(joint_names=["object_x", "object_y"], points=[_point(k) for k in range(3)])
    _stamp(m.header, 0, 0, "world")
    return m


def reference_internal_force():
    from trajectory_msgs.msg import JointTrajectory
    m = JointTrajectory(joint_names=["arm1_fx", "arm1_fy", "arm2_fx", "arm2_fy"],
                        points=[_point(k, effort_only=True) for k in range(2)])
    _stamp(m.header, 0, 0, "world")
    return m


def diagnostics():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    values = [KeyValue(key="sim_time_s", value="19.157000"), KeyValue(key="steps", value="19157"),
              KeyValue(key="rejected: stale stamp", value="3")]
    values += [KeyValue(key=f"k{i}" if i % 2 else s, value=s) for i, s in enumerate(QUOTED)]
    plant = DiagnosticStatus(level=DiagnosticStatus.OK, name="dualarm/plant", message="running",
                             hardware_id="dualarm_sim", values=values)
    controller = DiagnosticStatus(level=DiagnosticStatus.WARN, name="dualarm/controller",
                                  message="safe hold: no valid command (watchdog)")
    stale = DiagnosticStatus(level=DiagnosticStatus.STALE, name="dualarm/reference",
                             message="x" * 140)
    m = DiagnosticArray(status=[plant, controller, stale])
    _stamp(m.header, 1700000000, 999999999)
    return m


def clock():
    from rosgraph_msgs.msg import Clock
    m = Clock()
    m.clock.sec, m.clock.nanosec = 2147483647, 4294967295
    return m


def clock_negative():
    from rosgraph_msgs.msg import Clock
    m = Clock()
    m.clock.sec = -2147483648
    return m


# Types that are not on the graph, for the type strings the project's types lack.
def parameter_value():
    from rcl_interfaces.msg import ParameterValue
    return ParameterValue(type=9, bool_value=True, integer_value=-9223372036854775808,
                          double_value=-math.inf, string_value="true",
                          byte_array_value=[b"a", b"\x00", b"\xff"],
                          bool_array_value=[True, False],
                          integer_array_value=[1, 9223372036854775807],
                          double_array_value=[], string_array_value=QUOTED)


def parameter_descriptor():
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
    return ParameterDescriptor(name="plant.dt", type=3, description="period, s",
                               read_only=True,
                               floating_point_range=[FloatingPointRange(from_value=1e-05,
                                                                        to_value=0.1, step=0.0)])


def solid_primitive():
    from shape_msgs.msg import SolidPrimitive
    m = SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.4, 0.2, 1e-05])
    m.polygon.points = []
    return m


def uuid():
    from unique_identifier_msgs.msg import UUID
    m = UUID()
    m.uuid[:] = list(range(0, 256, 16))
    return m


def imu():
    from sensor_msgs.msg import Imu
    m = Imu()
    m.orientation_covariance[0] = -1.0
    m.angular_velocity_covariance[4] = 0.1
    return m


def field_type():
    from type_description_interfaces.msg import FieldType
    return FieldType(type_id=1, capacity=18446744073709551615, string_capacity=255,
                     nested_type_name="x" * 130)


def empty():
    from std_msgs.msg import Empty
    return Empty()


def byte_multi_array():
    from std_msgs.msg import ByteMultiArray
    return ByteMultiArray(data=[bytes([i]) for i in (0, 7, 10, 32, 65, 127, 128, 255)])


class BoundedStrings:
    """A message class the way rosidl generates them, for the string types that no
    installed message has: bounded strings in containers, wide strings, ``char``."""

    __slots__ = ("labels", "letter", "names", "wide", "wides")
    _fields_and_field_types = {"names": "sequence<string<5>, 3>", "labels": "string<4>[2]",
                               "wide": "wstring", "wides": "sequence<wstring<3>>",
                               "letter": "char"}

    @classmethod
    def get_fields_and_field_types(cls):
        return dict(cls._fields_and_field_types)

    def __init__(self):
        from rosidl_parser import definition as d
        # what the generated classes carry besides the type strings (the old tool read it)
        type(self).SLOT_TYPES = (d.BoundedSequence(d.BoundedString(5), 3),
                                 d.Array(d.BoundedString(4), 2), d.UnboundedWString(),
                                 d.UnboundedSequence(d.BoundedWString(3)), d.BasicType("char"))
        self.names, self.labels = ["ab", "yes", "abcde"], ["x", ""]
        self.wide, self.wides, self.letter = "wïde", ["ü", "no"], "c"


def bounded_strings():
    return BoundedStrings()


def numpy_scalars():
    """numpy.float64 passes the float check of a generated setter: a hand-built message."""
    import numpy
    from geometry_msgs.msg import Vector3
    return Vector3(x=numpy.float64(1e-05), y=numpy.float64(-0.0), z=numpy.float64(math.nan))


CASES = {f.__name__: f for f in (
    joint_states, arm1_wrench, object_state, joint_commands, effort_controller_commands,
    controller_state, controller_state_long, reference_trajectory, reference_internal_force,
    diagnostics, clock, clock_negative, parameter_value, parameter_descriptor, solid_primitive,
    uuid, imu, field_type, empty, byte_multi_array, bounded_strings, numpy_scalars)}

#: ``echo`` options: the variant's name and the keyword arguments of ``format_echo``.
#: The tool's default is ``truncate_length=128``; ``--full-length`` is ``None``.
OPTIONS = {"default": {}, "no_arr": {"no_arr": True}, "no_str": {"no_str": True},
           "flow_style": {"flow_style": True}, "full_length": {"truncate_length": None}}
EXTRA_OPTIONS = {
    "truncate_3": {"truncate_length": 3}, "truncate_0": {"truncate_length": 0},
    "no_arr_no_str": {"no_arr": True, "no_str": True},
    "flow_style_no_arr": {"flow_style": True, "no_arr": True},
    "flow_style_truncate_2": {"flow_style": True, "truncate_length": 2},
}
TRUNCATED = ("controller_state_long", "diagnostics", "reference_trajectory", "parameter_value",
             "field_type", "byte_multi_array", "bounded_strings")

#: ``--field`` selections: (case, field path, options).
FIELDS = [
    ("joint_states", "header", {}), ("joint_states", "header.stamp", {}),
    ("joint_states", "header.stamp.sec", {}), ("joint_states", "header.frame_id", {}),
    ("joint_states", "name", {}), ("joint_states", "position", {}),
    ("joint_states", "velocity", {}), ("joint_states", "..position.", {}),
    ("joint_states", "header", {"flow_style": True}), ("joint_states", "header", {"no_str": True}),
    ("arm1_wrench", "wrench.force.z", {}), ("arm1_wrench", "wrench.torque.x", {}),
    ("arm1_wrench", "wrench", {"flow_style": True}), ("arm1_wrench", "header.frame_id", {}),
    ("object_state", "pose.covariance", {}), ("object_state", "twist.covariance", {}),
    ("object_state", "pose.pose.position", {}), ("object_state", "pose", {"no_arr": True}),
    ("object_state", "child_frame_id", {}),
    ("controller_state_long", "position", {}), ("controller_state_long", "header.frame_id", {}),
    ("controller_state_long", "header", {}),
    ("effort_controller_commands", "layout.dim", {}), ("effort_controller_commands", "data", {}),
    ("effort_controller_commands", "layout", {"no_arr": True}),
    ("reference_trajectory", "points", {}),
    ("reference_trajectory", "joint_names", {"no_arr": True}),
    ("diagnostics", "status", {}), ("diagnostics", "header", {}),
    ("clock", "clock", {}), ("clock", "clock.nanosec", {}),
    ("parameter_value", "byte_array_value", {}), ("parameter_value", "bool_value", {}),
    ("parameter_value", "string_array_value", {}), ("parameter_value", "double_value", {}),
    ("uuid", "uuid", {}), ("solid_primitive", "dimensions", {}), ("solid_primitive", "polygon", {}),
    ("imu", "orientation", {}), ("imu", "orientation_covariance", {}),
    ("bounded_strings", "names", {}), ("numpy_scalars", "x", {}),
]


def variants():
    """``(file name, case, field, options)`` of every echo golden."""
    out = []
    for case in CASES:
        chosen = dict(OPTIONS)
        if case in TRUNCATED:
            chosen.update(EXTRA_OPTIONS)
        for name, kwargs in chosen.items():
            out.append((f"{case}.{name}.txt", case, None, kwargs))
    for case, field, kwargs in FIELDS:
        name = "field_" + re.sub(r"\W", "_", field) + "".join("." + k for k in sorted(kwargs))
        out.append((f"{case}.{name}.txt", case, field, kwargs))
    return out


VARIANTS = variants()


def echo_text(msg, field, kwargs) -> str:
    """What ``echo`` of the package under test writes for ``msg``."""
    from dualarm_ros.topic.echo import format_echo, parse_field, select_typed_field
    value, type_string = (msg, None) if field is None else select_typed_field(msg, parse_field(field))
    return format_echo(value, type_string, **kwargs)


# ----------------------------------------------------------------------- hz and QoS
def arrival_times():
    """Receive times (ns) of a 20 Hz stream with jitter, a 1.7 s stall and a clock reset."""
    rng = random.Random(20240611)
    t, times = 1_000_000_000, []
    for k in range(500):
        t += int(50e6 + rng.gauss(0.0, 2e6)) + (1_700_000_000 if k == 120 else 0)
        if k == 200:
            t = 500_000_000          # receive clock went backwards: the monitor starts over
        times.append(t)
    return times


def hz_text(rate_monitor_class) -> str:
    """The report after each arrival that produced one, for two window sizes."""
    lines = []
    for window in (10000, 25):
        monitor = rate_monitor_class(window)
        for k, t in enumerate(arrival_times()):
            monitor.add(t)
            text = monitor.report()
            if text is not None:
                lines.append(f"window={window} message={k}\n{text}")
    return "\n".join(lines) + "\n"


PUBLISHERS = [(), ("reliable/volatile",), ("reliable/transient_local",),
              ("best_effort/volatile",), ("best_effort/transient_local",),
              ("reliable/volatile", "best_effort/volatile"),
              ("reliable/transient_local", "reliable/volatile"),
              ("best_effort/transient_local", "reliable/transient_local")]
FORCED = [{}, {"reliability": "reliable"}, {"reliability": "best_effort"},
          {"durability": "transient_local"}, {"durability": "volatile"}, {"depth": 1},
          {"reliability": "best_effort", "durability": "volatile", "depth": 300}]


def qos_text(choose_qos) -> tuple[str, list[str]]:
    """One line per (publishers, forced options): the profile and the number of notes."""
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    lines, notes = [], []
    for pubs, forced in itertools.product(PUBLISHERS, FORCED):
        offered = []
        for p in pubs:
            r, d = p.split("/")
            offered.append(QoSProfile(depth=10,
                                      reliability=QoSReliabilityPolicy.get_from_short_key(r),
                                      durability=QoSDurabilityPolicy.get_from_short_key(d)))
        err = io.StringIO()
        with redirect_stderr(err):
            q = choose_qos(offered, **forced)
        said = err.getvalue().splitlines()
        notes += said
        lines.append(f"publishers={','.join(pubs) or '-'} forced={forced} -> {q.reliability.name} "
                     f"{q.durability.name} {q.history.name} depth={q.depth} "
                     f"liveliness={q.liveliness.name} notes={len(said)}")
    return "\n".join(lines) + "\n", notes


# ----------------------------------------------------------------------- the tests
@pytest.mark.parametrize("name, case, field, kwargs", VARIANTS, ids=[v[0][:-4] for v in VARIANTS])
def test_echo_matches_golden(name, case, field, kwargs):
    expected = (GOLDEN / name).read_text(encoding="utf-8")
    assert echo_text(CASES[case](), field, kwargs) == expected


def test_golden_directory_holds_exactly_the_cases():
    on_disk = {p.name for p in GOLDEN.iterdir()} - {HZ_GOLDEN.name, QOS_GOLDEN.name}
    assert on_disk == {v[0] for v in VARIANTS}


@pytest.mark.parametrize("option", sorted((set(OPTIONS) | set(EXTRA_OPTIONS)) - {"default"}))
def test_every_option_changes_some_golden(option):
    """An option whose goldens all equal the default ones would test nothing."""
    names = [v[0] for v in VARIANTS if v[2] is None and v[0].endswith(f".{option}.txt")]
    assert names
    assert any((GOLDEN / n).read_text(encoding="utf-8")
               != (GOLDEN / n.replace(f".{option}.", ".default.")).read_text(encoding="utf-8")
               for n in names), option


def test_goldens_hold_the_awkward_values():
    text = {n: (GOLDEN / n).read_text(encoding="utf-8") for n, *_ in VARIANTS}
    js = text["joint_states.default.txt"]
    for line in ("- -0.0\n", "- 1.0e-05\n", "- .nan\n", "- .inf\n", "- -.inf\n", "- 1.0e+16\n",
                 "- 5.0e-324\n", "  frame_id: ''\n", "effort:\n"):
        assert line in js, line
    diag = text["diagnostics.default.txt"]
    for line in ("- key: 'yes'\n", "  value: ':'\n", "  value: ''\n", "  value: 'null'\n",
                 "  value: '12'\n", "- level: \"\\0\"\n", "  value: '...'\n"):
        assert line in diag, line
    assert "nanosec: 4294967295\n" in text["clock.default.txt"]
    assert "- '...'\n" in text["controller_state_long.default.txt"]
    assert "frame_id: " + "f" * 128 + "...\n" in text["controller_state_long.default.txt"]
    # an array field is YAML, as inside the whole message (not Python's array('d', [...]))
    assert text["joint_states.field_position.txt"].startswith("- 0.7420282581774988\n- -0.0\n- 1.0e-05\n")
    assert text["empty.default.txt"] == "{}\n---\n"
    # the goldens are YAML where they should be: loading gives the values back
    loaded = yaml.safe_load(js.split("---\n")[0])
    assert loaded["position"][2] == 1e-05 and math.copysign(1.0, loaded["position"][1]) < 0
    assert math.isnan(loaded["velocity"][1]) and loaded["effort"][1] == 1e16


def test_hz_reports_match_golden():
    from dualarm_ros.topic.hz import RateMonitor
    expected = HZ_GOLDEN.read_text()
    assert expected.count("average rate: ") > 20
    assert hz_text(RateMonitor) == expected


def test_qos_choice_matches_golden():
    from dualarm_ros.topic.api import choose_qos
    text, notes = qos_text(choose_qos)
    assert text == QOS_GOLDEN.read_text()
    # our own wording, but each note names the policy it falls back on
    assert notes and all(("best_effort" in n) != ("volatile" in n) for n in notes), notes


def test_field_errors_name_the_path_and_the_fields():
    from dualarm_ros.topic.api import ToolError
    from dualarm_ros.topic.echo import parse_field, select_field
    with pytest.raises(ToolError, match=r"--field header\.nope: std_msgs/msg/Header has no "
                                        r"field 'nope' \(it has stamp, frame_id\)"):
        select_field(joint_states(), parse_field("header.nope"))
    with pytest.raises(ToolError, match=r"--field name\.x: 'name' is not a message, so it "
                                        r"has no field 'x'"):
        select_field(joint_states(), parse_field("name.x"))
    with pytest.raises(ToolError, match=r"--field '\.\.': names no field"):
        parse_field("..")


# ------------------------------------------------------------- captured examples of msg_docs
def _fill(msg, data):
    """Set the fields of ``msg`` from the mapping ``yaml.safe_load`` gave for an echo."""
    from dualarm_ros.runtime.messages import get_message
    types = msg.get_fields_and_field_types()
    assert list(data) == list(types)
    for name, value in data.items():
        type_str = types[name]
        nested = re.fullmatch(r"(?:sequence<)?(\w+/\w+)(?:>)?", type_str)
        if nested:
            cls = get_message(nested.group(1))
            if type_str.startswith("sequence<"):
                value = [_fill(cls(), v) for v in value]
            else:
                value = _fill(getattr(msg, name), value)
        elif type_str == "octet":
            value = value.encode("latin-1")
        setattr(msg, name, value)
    return msg


def _doc_examples():
    out = []
    for page in sorted((ROOT / "msg_docs").glob("*.md")):
        text = page.read_text()
        m = re.search(r"^\| type \| `(\S+)` \|$", text, re.MULTILINE)
        if m and "```yaml\n" in text:
            example = text.split("```yaml\n", 1)[1].split("\n```", 1)[0] + "\n"
            if not example.startswith("(not captured)") and "(cut)" not in example:
                out.append(pytest.param(m.group(1), example, id=page.stem))
    return out


@pytest.mark.parametrize("type_name, example", _doc_examples())
def test_echo_reproduces_the_captured_examples_of_msg_docs(type_name, example):
    """The pages' examples are what the tool printed in a live run; the same values give
    the same text."""
    from dualarm_ros.runtime.messages import get_message
    msg = _fill(get_message(type_name)(), yaml.safe_load(example.split("---\n")[0]))
    assert echo_text(msg, None, {}) == example


def test_doc_examples_are_found():
    assert len(_doc_examples()) >= 6


def test_doctests_of_the_package():
    """The examples in the docstrings (pytest's doctest run does not reach this package)."""
    attempted = 0
    for name in ("", ".api", ".to_yaml", ".echo", ".hz", ".list", ".cli"):
        module = importlib.import_module("dualarm_ros.topic" + name)
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, module.__name__
        attempted += result.attempted
    assert attempted >= 10


# ----------------------------------------------------------------------- writing the goldens
def write_goldens(echo=echo_text, rate_monitor_class=None, choose_qos=None) -> None:
    """(Re)write every golden with the given implementation (default: the package)."""
    if rate_monitor_class is None:
        from dualarm_ros.topic.hz import RateMonitor as rate_monitor_class
    if choose_qos is None:
        from dualarm_ros.topic.api import choose_qos
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name, case, field, kwargs in VARIANTS:
        (GOLDEN / name).write_text(echo(CASES[case](), field, kwargs), encoding="utf-8")
    HZ_GOLDEN.write_text(hz_text(rate_monitor_class))
    QOS_GOLDEN.write_text(qos_text(choose_qos)[0])
    print(f"wrote {len(VARIANTS) + 2} goldens to {GOLDEN}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(__doc__.split("\n\n")[-1].strip())
    sys.path.insert(0, str(ROOT))
    write_goldens()
