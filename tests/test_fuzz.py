"""Property-based fuzzing of the input path: the in-place CDR readers, the schema and the
scenario loader (the node callbacks are in ``test_fuzz_nodes.py``).

What is claimed, each over random and mutated input:

- a template's fast read (:meth:`CdrTemplate.matches` then :meth:`CdrTemplate.unpack`,
  the only way the nodes call it) either says "not my layout" or returns exactly what
  rclpy's full decoder reads from the same bytes, and it takes exactly its own layout;
- a reference window read from its bytes (``trajectory_window_bytes``,
  ``trajectory_positions_bytes``, ``internal_force_window_bytes``, the viz node's way)
  gives what rclpy's decoding and the message functions give, or the same refusal;
- a parameter value or a scenario mapping either loads, or is refused with
  :class:`ParameterError` naming the parameter; never another exception;
- a scenario file, however mangled, loads or is refused with :class:`ParameterError`.

The budget is the ``dualarm`` Hypothesis profile in ``conftest.py``.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from pathlib import Path

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message

from dualarm_ros.nodes import reference_windows
from dualarm_ros.nodes.reference_windows import (WindowRefused, internal_force_window, internal_force_window_bytes,
                                                 trajectory_positions_bytes, trajectory_window, trajectory_window_bytes)
from dualarm_ros.runtime.cdr import encode, joint_state_template, wrench_template
from dualarm_ros.runtime.stamps import stamp_to_ns
from dualarm_sim.names import internal_force_names, joint_names
from dualarm_sim.errors import ParameterError
from dualarm_sim.params.scenario import (CONFIG_DIR, SECTIONS, ArmParams, Scenario, load_scenario,
                                scenario_from_dict, scenario_to_dict)

# ------------------------------------------------------------------ strategies
#: Floats a hostile sender would pick, and every other float (NaN payloads included).
EXTREME = [math.nan, math.inf, -math.inf, 1.7976931348623157e308, -1.7976931348623157e308,
           5e-324, -0.0, 1e4, math.nextafter(1e4, math.inf)]
floats = st.one_of(st.sampled_from(EXTREME), st.floats(),
                   st.integers(0, 2**64 - 1).map(lambda b: struct.unpack("<d", b.to_bytes(8, "little"))[0]))
sec32 = st.one_of(st.sampled_from([0, 1, -1, 2**31 - 1, -2**31]), st.integers(-2**31, 2**31 - 1))
nsec32 = st.one_of(st.sampled_from([0, 999_999_999, 1_000_000_000, 2**32 - 1]), st.integers(0, 2**32 - 1))


def _same(a: float, b: float) -> bool:
    """Equal bit for bit (NaN payloads and the sign of zero included)."""
    return struct.pack("<d", a) == struct.pack("<d", b)


@st.composite
def mutated(draw, data: bytes) -> bytes:
    """``data`` after 1-4 mutations: bit flips, byte overwrites, truncation, extension,
    and 4-byte length fields (a CDR string or sequence length) set to other counts."""
    b = bytearray(data)
    # Aligned uint32 words small enough to be a count: the string and sequence lengths.
    lengths = [o for o in range(4, len(b) - 3, 4) if struct.unpack_from("<I", b, o)[0] <= 1024]
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "byte", "truncate", "extend", "length", "word"]))
        if kind in ("flip", "byte") and b:
            i = draw(st.integers(0, len(b) - 1))
            b[i] = b[i] ^ (1 << draw(st.integers(0, 7))) if kind == "flip" else draw(st.integers(0, 255))
        elif kind == "truncate":
            del b[draw(st.integers(0, len(b))):]
        elif kind == "extend":
            b += draw(st.binary(min_size=1, max_size=16))
        elif kind == "length":
            # The same draws whatever the bytes hold: a stamp set from the present changes
            # which words look like counts from one run of an example to the next, and
            # Hypothesis refuses a strategy whose draws depend on anything but its own.
            pick = draw(st.integers(0, 255))
            o = lengths[pick % len(lengths)] if lengths else None
            n = struct.unpack_from("<I", b, o)[0] if o is not None and o + 4 <= len(b) else 0
            new = draw(st.sampled_from([0, 1, n - 1, n + 1, n + 8, 2**31, 2**32 - 1]))
            if o is not None and o + 4 <= len(b):
                struct.pack_into("<I", b, o, new % 2**32)
        elif kind == "word" and len(b) >= 8:
            o = draw(st.integers(0, (len(b) - 4) // 4)) * 4
            struct.pack_into("<I", b, o, draw(st.integers(0, 2**32 - 1)))
    return bytes(b)


# -------------------------------------------------------------- the CDR readers
READER_EXAMPLES = settings(max_examples=150)  # per template: four of them


def _js_fields(msg, fields):
    return {f: tuple(getattr(msg, f)) for f in fields}


#: The templates the nodes read input with, and how to read the same values from a
#: message rclpy decoded: plant commands (effort only), controller joint states (2 and 3
#: arms) and wrenches.
READERS = {
    "commands": (joint_state_template(joint_names(2), ("effort",)), lambda m: _js_fields(m, ["effort"])),
    "joint_states": (joint_state_template(joint_names(2)),
                     lambda m: _js_fields(m, ["position", "velocity", "effort"])),
    "joint_states_k3": (joint_state_template(joint_names(3)),
                        lambda m: _js_fields(m, ["position", "velocity", "effort"])),
    "wrench": (wrench_template("world"), lambda m: {"fx": m.wrench.force.x, "fy": m.wrench.force.y}),
}


def check_fast_read(tpl, decode_values, data: bytes) -> bool:
    """The fast read's contract, as the nodes use it: ``matches`` is a bool and, when it
    is True, the bytes are a valid message and ``unpack`` reads what rclpy reads."""
    ok = tpl.matches(data)
    assert ok is True or ok is False
    if not ok:
        return False
    fast = tpl.unpack(data)
    msg = deserialize_message(data, tpl.msg_type)  # must not raise: the fast path took it
    assert fast["stamp"] == stamp_to_ns(msg.header.stamp)
    for name, want in decode_values(msg).items():
        got = fast[name]
        if isinstance(want, tuple):
            assert len(got) == len(want) and all(map(_same, got, want)), (name, got, want)
        else:
            assert _same(got, want), (name, got, want)
    return True


@st.composite
def packed(draw, reader: str):
    """A valid message in the template's layout, with any stamp and any numbers."""
    tpl, _ = READERS[reader]
    sec, nsec = draw(sec32), draw(nsec32)
    arrays = {name: (tuple(draw(floats) for _ in range(n)) if n else draw(floats))
              for name, (_, _, n) in tpl.array_slots.items()}
    data = bytearray(tpl.pack({"stamp": 0}, arrays))
    struct.pack_into("<iI", data, tpl.stamp_offsets["stamp"], sec, nsec)
    return bytes(data), sec * 1_000_000_000 + nsec, arrays


@pytest.mark.parametrize("reader", list(READERS))
@READER_EXAMPLES
@given(data=st.data())
def test_fast_read_of_a_valid_message_is_exact(reader, data):
    tpl, decode_values = READERS[reader]
    raw, stamp, arrays = data.draw(packed(reader))
    assert check_fast_read(tpl, decode_values, raw)
    got = tpl.unpack(raw)
    assert got["stamp"] == stamp
    for name, want in arrays.items():
        assert all(map(_same, got[name], want)) if isinstance(want, tuple) else _same(got[name], want)


@pytest.mark.parametrize("reader", list(READERS))
@READER_EXAMPLES
@given(data=st.data())
def test_fast_read_of_mutated_bytes_rejects_or_agrees_with_rclpy(reader, data):
    tpl, decode_values = READERS[reader]
    raw, _, _ = data.draw(packed(reader))
    check_fast_read(tpl, decode_values, data.draw(mutated(raw)))


@pytest.mark.parametrize("reader", list(READERS))
@READER_EXAMPLES
@given(raw=st.binary(max_size=400))
def test_fast_read_of_random_bytes_rejects_or_agrees_with_rclpy(reader, raw):
    tpl, decode_values = READERS[reader]
    check_fast_read(tpl, decode_values, raw)


# Names the plant and the controller could meet: their own, near misses, anything (no
# NUL: a CDR string ends at the first one, in rclpy as in encode; no lone surrogate: not UTF-8).
NAME = st.one_of(st.sampled_from(joint_names(3) + ["arm1_joint", "arm1_joint1 ", "ARM1_JOINT1", ""]),
                 st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=14))


@given(names=st.one_of(st.just(joint_names(2)), st.permutations(joint_names(2)), st.lists(NAME, max_size=5)),
       frame=st.sampled_from(["", "world", "w"]), data=st.data())
def test_fast_read_takes_exactly_its_layout(names, frame, data):
    """A JointState of any names, frame and array lengths: the fast read takes it exactly
    when it is the template's layout (names, frame id and every length), and then reads
    rclpy's values; encode is what rclpy decodes."""
    from sensor_msgs.msg import JointState

    lengths = data.draw(st.lists(st.sampled_from([len(names), 0, 4, 5]), min_size=3, max_size=3))
    msg = JointState(name=names, **{f: [data.draw(floats) for _ in range(n)]
                                    for f, n in zip(("position", "velocity", "effort"), lengths)})
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = data.draw(sec32), data.draw(st.integers(0, 2**32 - 1))
    raw = encode(msg)
    back = deserialize_message(raw, JointState)
    assert list(back.name) == names and back.header == msg.header
    assert all(len(getattr(back, f)) == n for f, n in zip(("position", "velocity", "effort"), lengths))
    for reader, fields in (("commands", ("effort",)), ("joint_states", ("position", "velocity", "effort"))):
        tpl, decode_values = READERS[reader]
        layout = (names == joint_names(2) and frame == ""
                  and all(n == (4 if f in fields else 0) for f, n in zip(("position", "velocity", "effort"), lengths)))
        assert check_fast_read(tpl, decode_values, raw) == layout, reader


# ------------------------------------------------------- the reference windows' bytes
DT_NS = 1_000_000
FORCE_NAMES = internal_force_names(3)


def _window(force: bool, stamp: int, ticks, values, serializer=encode) -> bytes:
    """A window as the reference node sends it: ``values`` per tick (x, v, a pairs, or the
    efforts), serialized by ``serializer`` (rclpy's, in the node)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=FORCE_NAMES if force else ["object_x", "object_y"])
    msg.header.frame_id = "world"
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    for tick, v in zip(ticks, values):
        p = (JointTrajectoryPoint(effort=list(v)) if force else
             JointTrajectoryPoint(positions=list(v[0:2]), velocities=list(v[2:4]), accelerations=list(v[4:6])))
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(tick * DT_NS, 1_000_000_000)
        msg.points.append(p)
    return serializer(msg)


def _by_message(data: bytes, force: bool):
    """The window as rclpy's decoding and the message functions read it, or "refused"."""
    from trajectory_msgs.msg import JointTrajectory

    try:
        msg = deserialize_message(data, JointTrajectory)
    except Exception:
        return "refused"
    stamp = stamp_to_ns(msg.header.stamp)
    try:
        if force:
            return stamp, internal_force_window(msg, FORCE_NAMES, stamp, DT_NS)
        return (stamp, *trajectory_window(msg, stamp, DT_NS))
    except WindowRefused:
        return "refused"


def _by_bytes(data: bytes, force: bool):
    try:
        if force:
            return internal_force_window_bytes(data, FORCE_NAMES, DT_NS)
        got = trajectory_window_bytes(data, DT_NS)
    except WindowRefused:
        if not force:  # the viz node's reader refuses it too
            with pytest.raises(WindowRefused):
                trajectory_positions_bytes(data, DT_NS)
        return "refused"
    stamp, first, knots = got
    assert trajectory_positions_bytes(data, DT_NS) == (stamp, first, [x for x, _v, _a in knots])
    return got


@st.composite
def windows(draw):
    """``(force, bytes)``: a window of any stamp and values, mostly on consecutive ticks."""
    force = draw(st.booleans())
    first = draw(st.integers(-5, 40_000))
    n = draw(st.integers(0, 6))
    ticks = [first + j for j in range(n)] if force or draw(st.integers(0, 3)) else draw(st.lists(st.integers(0, 99), min_size=n, max_size=n))
    if force:
        ticks = sorted(set(ticks)) if draw(st.integers(0, 3)) else ticks
    width = len(FORCE_NAMES) if force else 6
    values = [[draw(floats) if draw(st.integers(0, 9)) == 0 else draw(st.floats(-10, 10)) for _ in range(width)]
              for _ in ticks]
    stamp = draw(st.integers(0, 2**31 - 1)) * 1_000_000_000 + draw(st.integers(0, 999_999_999))
    return force, _window(force, stamp, ticks, values)


@settings(max_examples=300)
@given(window=windows(), data=st.data())
def test_a_window_read_from_its_bytes_is_the_decoded_window(window, data):
    force, raw = window
    for b in (raw, data.draw(mutated(raw))):
        assert _by_bytes(b, force) == _by_message(b, force)


@given(force=st.booleans(), raw=st.binary(max_size=300))
def test_random_bytes_read_as_a_window_are_the_decoded_window_or_refused(force, raw):
    assert _by_bytes(raw, force) == _by_message(raw, force)


@pytest.mark.parametrize("force", [False, True])
def test_the_reference_nodes_windows_are_read_without_decoding_a_message(force, monkeypatch):
    """The reference node's own windows (rclpy's serializer, with its stray bytes after the
    message) take the fast read: rclpy's decoding is never asked."""
    from rclpy.serialization import serialize_message

    def refuse(data, topic):
        raise AssertionError("decoded in full")

    ticks = range(1000, 1020)
    values = [[5.0, 5.0, -5.0, -5.0, 0.0, 0.0] if force else [0.8 + 1e-4 * t, 0.8, 0.1, 0.0, 0.0, 0.2] for t in ticks]
    raw = _window(force, 1_798_000_000_000_000_000, ticks, values, serialize_message)
    want = _by_message(raw, force)
    monkeypatch.setattr(reference_windows, "_deserialize", refuse)
    assert _by_bytes(raw, force) == want != "refused"


# ------------------------------------------------------------------- the schema
#: Any value a YAML file, a --set or a Python caller could hand a parameter.
SCALAR = st.one_of(st.none(), st.booleans(), st.integers(), st.sampled_from([10**400, -10**400, 2**63]),
                   floats, st.text(max_size=8), st.sampled_from(["up", "sign", "paper", "cosine", "1.0", "nan"]))
ANY = st.recursive(SCALAR, lambda inner: st.one_of(
    st.lists(inner, max_size=7), st.dictionaries(st.one_of(st.text(max_size=6), st.integers()), inner, max_size=3)),
    max_leaves=12)
NEAR = st.one_of(ANY, st.lists(floats, min_size=1, max_size=7), st.integers(-3, 1100))

#: (section, class, field, spec, default) for every parameter of the schema.
FIELDS = [(s, cls, f.name, f.metadata["spec"], f.default if f.default is not dataclasses.MISSING else f.default_factory())
          for s, cls in [("arm", ArmParams), *SECTIONS.items()] for f in dataclasses.fields(cls) if "spec" in f.metadata]


def _valid(value, spec, default) -> bool:
    """What the schema promises a stored value is."""
    if spec.choices is not None:
        return value in spec.choices
    if isinstance(default, (bool, str)):
        return type(value) is type(default)
    values = value if isinstance(default, tuple) else (value,)
    if isinstance(default, tuple) and (type(value) is not tuple
                                       or spec.length is not None and len(value) != spec.length):
        return False
    if isinstance(default, int) and type(value) is not int:
        return False
    return all(type(v) in (int, float) and math.isfinite(v)
               and (spec.lo is None or v > spec.lo or (v == spec.lo and not spec.lo_open))
               and (spec.hi is None or v <= spec.hi) for v in values)


@settings(max_examples=300)
@given(field=st.sampled_from(FIELDS), value=NEAR)
@example(field=next(f for f in FIELDS if f[2] == "substeps"), value=math.inf)     # OverflowError
@example(field=next(f for f in FIELDS if f[2] == "substeps"), value=math.nan)     # ValueError
@example(field=next(f for f in FIELDS if f[2] == "k_d"), value=10**400)           # OverflowError
def test_a_parameter_value_is_stored_valid_or_refused_by_name(field, value):
    section, cls, name, spec, default = field
    try:
        obj = cls(**{name: value})
    except ParameterError as err:
        assert str(err).startswith(f"{section}.{name}"), str(err)
        return
    stored = getattr(obj, name)
    assert _valid(stored, spec, default), (value, stored)
    assert cls(**{name: stored}) == obj  # the stored form validates to itself


SCENARIOS = sorted(p.stem for p in (CONFIG_DIR / "scenarios").glob("*.yaml"))
LOADED = {name: load_scenario(name) for name in SCENARIOS}  # parsed once: YAML is the slow part
TOP_KEYS = ["name", "description", "method", "arms", *SECTIONS]


@st.composite
def scenario_edit(draw):
    """One edit of a config scenario's mapping: (the mapping, where it was edited)."""
    d = scenario_to_dict(LOADED[draw(st.sampled_from(SCENARIOS))])
    where = draw(st.sampled_from(["top", "section", "arm", "arms", "whole"]))
    if where == "whole":
        return draw(ANY), None
    if where == "top":
        key = draw(st.one_of(st.sampled_from(TOP_KEYS), st.text(max_size=6), st.integers()))
        if draw(st.booleans()):
            d.pop(key, None)
        else:
            d[key] = draw(ANY)
        return d, str(key)
    if where == "arms":
        d["arms"] = draw(st.one_of(ANY, st.lists(st.sampled_from(d["arms"]), max_size=4)))
        return d, "arms"
    block, label = ((d["arms"][i := draw(st.integers(0, len(d["arms"]) - 1))], f"arms[{i}]") if where == "arm"
                    else (d[s := draw(st.sampled_from(list(SECTIONS)))], s))
    key = draw(st.one_of(st.sampled_from(sorted(block)), st.text(max_size=6), st.integers()))
    if draw(st.booleans()):
        block.pop(key, None)
    else:
        block[key] = draw(NEAR)
    return d, label


def _names_a_place(msg: str) -> bool:
    """A refusal names where: a parameter, a section, the arms, the method or the mapping."""
    return any(w in msg for w in ["arms", "method", "scenario", "reference.F_Id", *SECTIONS])


@settings(max_examples=200)
@given(edit=scenario_edit())
@example(edit=([1], None))                                # TypeError from dict()
@example(edit=({"controller": "abc"}, "controller"))      # ValueError from dict()
@example(edit=({"arms": 5}, "arms"))                      # TypeError: not iterable
@example(edit=({"controller": {1: 2}}, "controller"))     # TypeError from ", ".join
def test_a_scenario_mapping_loads_or_is_refused_by_name(edit):
    data, where = edit
    try:
        sc = scenario_from_dict(data)
    except ParameterError as err:
        assert _names_a_place(str(err)), str(err)
        if where is not None and where not in ("name", "description", "method", "arms"):
            assert where in str(err) or "reference.F_Id" in str(err) or "arms" in str(err), (where, str(err))
        return
    assert isinstance(sc, Scenario) and sc.k >= 2
    assert scenario_from_dict(scenario_to_dict(sc), name=sc.name) == sc


@settings(max_examples=200)
@given(key=st.one_of(st.sampled_from([f"{s}.{f[2]}" for f in FIELDS if (s := f[0]) != "arm"]),
                     st.sampled_from(["controller.", ".K_I", "arms.base", "controller.SECTION", "K_I"]),
                     st.text(max_size=12)),
       value=NEAR)
def test_an_override_applies_or_is_refused_by_name(key, value):
    try:
        sc = LOADED["paper"].with_overrides({key: value})
    except ParameterError as err:
        assert key in str(err) or str(err).startswith(key.partition(".")[0]), (key, str(err))
        return
    section, _, name = key.partition(".")
    _, _, _, spec, default = next(f for f in FIELDS if f[0] == section and f[2] == name)
    assert _valid(getattr(getattr(sc, section), name), spec, default)


# ------------------------------------------------------------- scenario files
@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@st.composite
def mangled_file(draw) -> bytes:
    """A config scenario file after edits of its text: lines dropped, doubled or cut,
    characters inserted, or its bytes mutated."""
    text = (CONFIG_DIR / "scenarios" / f"{draw(st.sampled_from(SCENARIOS))}.yaml").read_text()
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["drop", "double", "cut", "insert", "indent"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "drop":
            del lines[i]
        elif kind == "double":
            lines.insert(i, lines[i])
        elif kind == "cut":
            lines[i] = lines[i][:draw(st.integers(0, len(lines[i])))]
        elif kind == "insert":
            j = draw(st.integers(0, len(lines[i])))
            lines[i] = lines[i][:j] + draw(st.sampled_from([":", "-", "[", "{", "'", "&a", "*a", "!!python/none",
                                                             "\t", " ", "1e999", "~", "\x07"])) + lines[i][j:]
        else:
            lines[i] = "  " + lines[i]
        if not lines:
            lines = [""]
    data = "".join(lines).encode()
    return draw(mutated(data)) if draw(st.booleans()) else data


@settings(max_examples=150)
@given(content=mangled_file())
@example(content=b"- a list\n")                  # TypeError from dict()
@example(content=b"controller: {k_d: 1\n")       # yaml.ParserError
@example(content=b"name: \xff\n")                # UnicodeDecodeError
def test_a_mangled_scenario_file_loads_or_is_refused(content, scratch):
    path = scratch / "mangled.yaml"
    path.write_bytes(content)
    try:
        sc = load_scenario(path)
    except ParameterError as err:
        assert _names_a_place(str(err)), str(err)
        return
    assert isinstance(sc, Scenario) and sc.k >= 2


# ------------------------------------------- the schema against bounds physics and the docs set
#: What physics, the paper (Zhu et al. 2023) and the docs require of each numeric parameter,
#: written here, not read from the schema: (lowest, whether the lowest itself is refused,
#: highest or None where only the schema's own caution sets one, why). The schema may be
#: stricter; it may never take a value outside these.
PHYSICAL = {
    "arm.link_lengths": (0.0, True, None, "a link has length"),
    "arm.link_masses": (0.0, True, None, "a point mass has mass"),
    "object.mass": (0.0, True, None, "the object has mass"),
    "object.gravity": (0.0, False, None, "g points down; 0 is free space"),
    "friction.viscous": (0.0, False, None, "friction dissipates"),
    "friction.coulomb": (0.0, False, None, "friction dissipates"),
    "friction.smoothing": (0.0, False, None, "a width"),
    "reference.omega": (0.0, False, None, "a frequency"),
    "reference.radius": (0.0, False, None, "a radius"),
    "reference.segment_time": (0.0, True, None, "a duration"),
    "reference.F_Id_step_time": (0.0, False, None, "a time after the start"),
    "controller.lambda_": (0.0, True, None, "sliding surface s = e_dot + lambda e is stable for lambda > 0"),
    "controller.k_d": (0.0, False, None, "a damping gain"),
    "controller.w": (0.0, False, None, "the switching gain"),
    "controller.K_I": (0.0, False, None, "the internal-force gain"),
    "controller.gamma": (0.0, True, None, "an adaptation rate"),
    "controller.fuzzy_width": (0.0, True, None, "a membership width"),
    "controller.adapt_gate": (0.0, False, None, "a speed"),
    "controller.boundary_layer": (0.0, True, None, "sat(s / phi) needs phi > 0"),
    "controller.torque_limit": (0.0, False, 10000.0, "0 turns it off; SECURITY.md: up to 10000 N*m"),
    "controller.disturbance_filter": (0.0, True, 1.0, "a first-order filter's gain, 0 < a <= 1"),
    "controller.load_observer": (0.0, False, 1.0, "a blend, 0 to 1"),
    "controller.model_object_mass": (0.0, False, None, "a mass; 0 is unknown"),
    "baseline.lambda_": (0.0, True, None, "as controller.lambda_"),
    "baseline.k_d": (0.0, False, None, "a damping gain"),
    "baseline.gamma_mass": (0.0, False, None, "an adaptation rate"),
    "baseline.mass0": (0.0, False, None, "a mass"),
    "sim.duration": (0.0, True, 3600.0, "SECURITY.md and docs: at most an hour"),
    "sim.dt": (0.0, True, None, "a time step"),
    "sim.substeps": (0.0, True, None, "at least one step per period"),
    "sim.wrench_delay_steps": (0.0, False, None, "a delay is not negative"),
    "sim.state_delay_steps": (0.0, False, None, "a delay is not negative"),
    "sim.noise_position": (0.0, False, None, "a standard deviation"),
    "sim.noise_velocity": (0.0, False, None, "a standard deviation"),
    "sim.noise_wrench": (0.0, False, None, "a standard deviation"),
    "sim.seed": (0.0, False, None, "numpy's seeds are not negative"),
    "sim.divergence_force": (0.0, True, None, "a threshold"),
    "sim.divergence_error": (0.0, True, None, "a threshold"),
    "sim.min_sin_elbow": (0.0, True, 1.0, "|sin q2| of a reachable pose, 0 is singular"),
    "graph.watchdog_timeout": (0.0, True, None, "a timeout"),
    "graph.hold_damping": (0.0, False, None, "damping dissipates"),
    "graph.hold_ramp": (0.0, False, None, "a duration"),
    "graph.max_command_torque": (0.0, True, None, "a bound on |tau|"),
    "graph.lockstep_timeout": (0.0, True, None, "a timeout"),
    "graph.start_delay": (0.0, False, None, "a delay"),
    "graph.reference_horizon": (0.0, True, None, "a duration"),
    "graph.reference_period": (0.0, True, None, "a period"),
    "graph.catch_up_wait": (0.0, False, None, "a wait"),
    "graph.controller_phase": (0.0, False, None, "a phase within the period"),
    "graph.state_timeout": (0.0, True, None, "a timeout"),
    "graph.controller_state_every": (0.0, True, None, "every n-th tick, n >= 1"),
    "graph.throttle_rate": (0.0, False, None, "a rate"),
    "plant.timestep": (0.0, True, None, "a time step"),
    "plant.solref_timeconst": (0.0, True, None, "a time constant"),
    "plant.solref_dampratio": (0.0, True, None, "a damping ratio"),
}
#: Numeric parameters with no physical bound: positions, velocities, phases, signed forces,
#: fuzzy centres (signed input values), the adaptive weights' start, MuJoCo's solimp.
SIGNED = {"arm.base", "arm.grasp_offset", "initial.x", "initial.xdot", "reference.center", "reference.amplitude",
          "reference.phase", "reference.waypoints", "reference.F_Id", "reference.F_Id_step",
          "controller.fuzzy_centers", "controller.theta0", "plant.solimp"}


def _numeric(default) -> bool:
    values = default if isinstance(default, tuple) else (default,)
    return all(type(v) in (int, float) for v in values)


def test_every_numeric_parameter_has_a_bound_written_here_or_is_signed():
    names = {f"{s}.{n}" for s, _c, n, spec, d in FIELDS if spec.choices is None and _numeric(d)}
    assert names - set(PHYSICAL) - SIGNED == set(), "give each a bound in PHYSICAL, or list it in SIGNED"
    assert set(PHYSICAL) | SIGNED <= names, "PHYSICAL or SIGNED names a parameter the schema lacks"


@pytest.mark.parametrize("full", sorted(PHYSICAL))
def test_the_schema_refuses_what_physics_and_the_docs_forbid(full):
    """Just below the lowest (the lowest itself where it is refused), far below, just above
    the highest, and the non-finite: each refused with the parameter's name."""
    lo, lo_refused, hi, why = PHYSICAL[full]
    section, _, name = full.partition(".")
    _s, cls, _n, _spec, default = next(f for f in FIELDS if f[0] == section and f[2] == name)
    integer = type(default[0] if isinstance(default, tuple) else default) is int
    bad = [lo - 1, -1e9 if not integer else -10**9] + ([lo] if lo_refused else [])
    if not integer:
        bad += [math.nextafter(lo, -math.inf), math.nan, math.inf, -math.inf]
    if hi is not None:
        bad += [hi + 1] + ([] if integer else [math.nextafter(hi, math.inf)])
    for v in bad:
        value = tuple(v for _ in default) if isinstance(default, tuple) else (int(v) if integer else v)
        with pytest.raises(ParameterError, match=f"^{section}.{name}"):
            cls(**{name: value})
            pytest.fail(f"{full} = {value!r} taken; physics: {why}")
