"""Parameters from the one schema: every node declares the whole scenario.

Every node declares the whole scenario as ROS parameters, generated from
:mod:`dualarm_sim.params.scenario`: ``scenario`` (a name in ``config/scenarios`` or a YAML path)
gives the defaults and the number of arms; then ``<section>.<name>`` for every field
(``controller.K_I``, ``sim.dt``, ...) and ``arm<i>.<name>`` per arm, each with a
descriptor holding its description, units, range and source. One params file (with the
``/**:`` wildcard) therefore configures the whole graph, and a value set at run time is
validated by the same dataclasses as in the library.

Whole numbers are accepted for float parameters everywhere (``-p controller.k_d:=60``, a
params file, a live set): they are converted to the declared type before rclpy checks it
(:func:`coerce`). A start-up override that the schema refuses, or that names no parameter,
raises :class:`ParameterError` with one line per bad value, before the node runs; a live
set of an undeclared name is refused naming it and its nearest valid names; an accepted
live set is logged at info level with its old and new value. A live set the schema refuses
is answered with the schema's own one line (name, value, allowed range and units), not
rclpy's range message: :meth:`ScenarioParameters._coerce` checks it before rclpy does.
"""

from __future__ import annotations

import dataclasses
import math
import re

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterNotDeclaredException, ParameterUninitializedException
from rclpy.parameter import Parameter

from dualarm_sim.errors import ParameterError
from dualarm_sim.params.scenario import (SECTIONS, ArmParams, RunParams, Scenario, check_overrides, load_scenario,
                                parameter_names, scenario_from_dict, scenario_to_dict, suggest)
from dualarm_sim.params.schema import check_value

from .rcl import allows_undeclared, declared_names, start_overrides

#: Parameters the nodes declare besides the scenario (and rclpy's own): a start-up override
#: of one of these names is no misspelling even in a process whose node does not declare it
#: (``run_all --set`` reaches every node).
NODE_PARAMETERS = ("scenario", "method", *(f.name for f in dataclasses.fields(RunParams)), "command_interface",
                   "follow.controller", "follow.plant", "follow.reference", "timing_file", "use_sim_time", "rate_hz",
                   "start_type_description_service")
#: rclpy's QoS overrides (``qos_overrides./topic.publisher.depth``) are no misspelling either.
NODE_PARAMETER_PREFIXES = ("qos_overrides.",)

_T = Parameter.Type


def _plain(value):
    """A parameter value as the schema takes it (arrays as lists)."""
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value


def coerce(param: Parameter, type_) -> Parameter:
    """``param`` converted to the declared ``type_`` where that loses nothing: a whole number
    for a double (``60`` for ``60.0``), an integral double for an integer, an integer array
    for a double array. Anything else is returned as it is, for rclpy and the schema to judge."""
    t, v = param.type_, param.value
    try:
        type_ = _T(type_)
    except ValueError:
        return param
    if type_ == _T.DOUBLE and t == _T.INTEGER:
        return Parameter(param.name, _T.DOUBLE, float(v))
    if type_ == _T.INTEGER and t == _T.DOUBLE and float(v).is_integer() and -2**63 <= v < 2**63:
        return Parameter(param.name, _T.INTEGER, int(v))
    if type_ == _T.DOUBLE_ARRAY and t == _T.INTEGER_ARRAY:
        return Parameter(param.name, _T.DOUBLE_ARRAY, [float(x) for x in v])
    return param


def _schema_type(value) -> _T:
    """The ROS type :func:`_declare` gives a schema value."""
    if isinstance(value, tuple):
        return _T.DOUBLE_ARRAY
    return _T.from_parameter_value(value)


def check_start_overrides(node, base: Scenario) -> None:
    """Validate the node's start-up overrides of scenario parameters against the schema and
    convert whole numbers to the declared type, before anything is declared.

    Raises ParameterError with one line per bad override: a value the schema refuses (its
    name, value, units and allowed range) or a name in a scenario section that is no
    parameter (with the nearest valid names).
    """
    overrides = start_overrides(node)
    known = parameter_names(base.k)
    defaults = {n: v for n, v in _schema_defaults(base)}
    values, errors = {}, []
    for name, p in overrides.items():
        if name in defaults:
            p = overrides[name] = coerce(p, _schema_type(defaults[name]))
            values[name] = _plain(p.value)
        elif name == "method":
            values[name] = p.value
        elif "." in name and (name.partition(".")[0] in SECTIONS or re.fullmatch(r"arm[0-9]+", name.partition(".")[0])):
            errors.append(f"{name} is not a parameter{suggest(name, known)}")
    errors += check_overrides(base, values)[1]
    if errors:
        raise ParameterError("\n".join(errors))


def _schema_defaults(base: Scenario):
    """``(ROS name, value in base)`` for every scenario parameter."""
    for section in SECTIONS:
        for f in _fields(SECTIONS[section]):
            yield f"{section}.{f.name}", getattr(getattr(base, section), f.name)
    for i, arm in enumerate(base.arms):
        for f in _fields(ArmParams):
            yield f"arm{i + 1}.{f.name}", getattr(arm, f.name)


def undeclared_overrides(nodes) -> list[str]:
    """One line per start-up override that no node of this process declared and that is not
    one of the graph's other parameters (:data:`NODE_PARAMETERS`): a misspelt name, which
    rclpy would ignore silently."""
    declared = set().union(*(declared_names(n) for n in nodes)) if nodes else set()
    given = set().union(*(start_overrides(n) for n in nodes)) if nodes else set()
    unknown = sorted(n for n in given - declared - set(NODE_PARAMETERS)
                     if not n.startswith(NODE_PARAMETER_PREFIXES))
    return [f"{n} is not a parameter{suggest(n, declared)}" for n in unknown]


class UndeclaredParameter(ParameterNotDeclaredException):
    """A live set of a name the node does not declare; ``str()`` names it (rclpy's own
    message listed none) and its nearest valid names. The parameter services return
    ``str()`` of a ParameterNotDeclaredException as the set's reason."""

    def __init__(self, name: str, node) -> None:
        super().__init__([name])
        self.text = f"{name} is not a parameter of {node.get_fully_qualified_name()}{suggest(name, declared_names(node))}"

    def __str__(self) -> str:
        return self.text

def _descriptor(name: str, spec, read_only: bool) -> ParameterDescriptor:
    text = spec.description
    if spec.units:
        text += f" [{spec.units}]"
    text += f"; allowed {spec.range_text()}; source: {spec.source}"
    d = ParameterDescriptor(name=name, description=text, read_only=read_only,
                            additional_constraints=spec.range_text())
    return d


def _declare(node, name: str, value, spec, read_only: bool) -> None:
    d = _descriptor(name, spec, read_only)
    if isinstance(value, tuple):
        if not value:
            node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, d)
            return
        value = [float(v) for v in value]
    elif isinstance(value, float) and spec.choices is None:
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.lo is None else float(spec.lo),
            to_value=math.inf if spec.hi is None else float(spec.hi), step=0.0)]
    elif isinstance(value, int) and not isinstance(value, bool) and spec.lo is not None and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    node.declare_parameter(name, value, d)


def _fields(cls):
    return [f for f in dataclasses.fields(cls) if "spec" in f.metadata]


def _default(f):
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def declare_scenario(node, dynamic_sections: tuple[str, ...] = ()) -> Scenario:
    """Declare the scenario's parameters on ``node`` and return the validated Scenario.

    Sections in ``dynamic_sections`` may change at run time (see :class:`ScenarioParameters`);
    all others are read-only.
    """
    node.declare_parameter("scenario", "paper", ParameterDescriptor(
        description="scenario name in config/scenarios or a YAML path; gives the defaults "
                    "and the number of arms", read_only=True))
    node.declare_parameter("method", "fuzzy_smc", ParameterDescriptor(
        description="controller: fuzzy_smc (Zhu et al. 2023) or baseline (adaptive position "
                    "control without friction compensation)", read_only=True,
        additional_constraints="one of 'fuzzy_smc', 'baseline'"))
    base = load_scenario(node.get_parameter("scenario").value)
    check_start_overrides(node, base)
    for section in SECTIONS:
        for f in _fields(SECTIONS[section]):
            _declare(node, f"{section}.{f.name}", getattr(getattr(base, section), f.name),
                     f.metadata["spec"], section not in dynamic_sections)
    for i, arm in enumerate(base.arms):
        for f in _fields(ArmParams):
            _declare(node, f"arm{i + 1}.{f.name}", getattr(arm, f.name), f.metadata["spec"], True)
    return read_scenario(node, base)


def declare_run(node, names: tuple[str, ...]) -> RunParams:
    """Declare the run parameters ``names`` of :class:`~dualarm_sim.params.scenario.RunParams` on
    ``node`` (read-only, descriptors from the schema) and return them validated: a start-up
    value the schema refuses raises ParameterError naming it, its value and the range."""
    fields = {f.name: f for f in _fields(RunParams)}
    overrides = start_overrides(node)
    given = {}
    for name in names:
        if name in overrides:
            p = overrides[name] = coerce(overrides[name], _schema_type(fields[name].default))
            given[name] = p.value
    RunParams(**given)  # before rclpy sees the values: the schema's one-line error
    for name in names:
        _declare(node, name, fields[name].default, fields[name].metadata["spec"], True)
    return RunParams(**{name: node.get_parameter(name).value for name in names})


def start_epoch_ns(run: RunParams, start_delay: float, now_ns: int) -> int:
    """Plant time 0 on the wall clock (ns): ``run.epoch_ns``, or ``start_delay`` s after
    ``now_ns`` when it is 0; 0 in lockstep (the sim clock starts at 0)."""
    if run.lockstep:
        return 0
    return run.epoch_ns or now_ns + int(start_delay * 1_000_000_000)


def _unchanged(node, name: str) -> Parameter:
    """``name`` at its current value, for rclpy's type checks to pass while the change is
    refused; a statically typed array declared without a value (a default of ``()``) is
    given as an empty array of its type."""
    try:
        return Parameter(name, value=node.get_parameter(name).value)
    except ParameterUninitializedException:
        return Parameter(name, Parameter.Type(node.describe_parameter(name).type), [])


def _value(node, name: str):
    try:
        v = node.get_parameter(name).value
    except ParameterUninitializedException:
        return []
    return _plain(v)


def read_scenario(node, base: Scenario, changed: dict | None = None) -> Scenario:
    """The Scenario the node's parameters describe, with ``changed`` (name -> value) applied."""
    changed = changed or {}
    data = scenario_to_dict(base)
    data["method"] = changed.get("method", _value(node, "method"))
    for section in SECTIONS:
        for f in _fields(SECTIONS[section]):
            name = f"{section}.{f.name}"
            data[section][f.name] = changed.get(name, _value(node, name))
    for i in range(base.k):
        for f in _fields(ArmParams):
            name = f"arm{i + 1}.{f.name}"
            data["arms"][i][f.name] = changed.get(name, _value(node, name))
    return scenario_from_dict(data, name=base.name)


def use_sim_time_change(node, params) -> str | None:
    """Why ``params`` may not be set on ``node``: a change of ``use_sim_time``, or None.

    rclpy leaves ``use_sim_time`` writable; switching clocks mid-run made a sim-clock
    reference build one window of ~1.8e12 knots (memory growing ~65 MB/s).
    """
    started = node.get_parameter("use_sim_time").value
    for p in params:
        if p.name == "use_sim_time" and p.value != started:
            return f"use_sim_time = {p.value!r}: it cannot change while the node runs (allowed: {started!r}, as started)"
    return None


def hold_use_sim_time(node) -> None:
    """Refuse every change of ``use_sim_time`` on ``node`` from now on (for a node without
    :class:`ScenarioParameters`, which refuses it too): the set fails with the reason."""
    def check(params) -> SetParametersResult:
        why = use_sim_time_change(node, params)
        return SetParametersResult(successful=why is None, reason=why or "")

    node.add_on_set_parameters_callback(check)


class ScenarioParameters:
    """Declares the scenario, validates every run-time change through the schema.

    ``on_change(new_scenario)`` is called after a change was accepted.
    """

    def __init__(self, node, dynamic_sections: tuple[str, ...] = (), on_change=None):
        self.node = node
        self.scenario = declare_scenario(node, dynamic_sections)
        self._base = self.scenario
        self._names = {n for n in declared_names(node) if "." in n or n == "method"}
        self._pending = None
        self._old = {}
        self._refused = None  # the schema's reason for the set in progress, found before rclpy's checks
        self._specs = {f"{section}.{f.name}": (f.metadata["spec"], _default(f))
                       for section in SECTIONS for f in _fields(SECTIONS[section])}
        self._specs.update({f"arm{i + 1}.{f.name}": (f.metadata["spec"], _default(f))
                            for i in range(self.scenario.k) for f in _fields(ArmParams)})
        self._on_change = on_change
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _coerce(self, params) -> list:
        """Before rclpy checks types: refuse an undeclared name by name, and convert whole
        numbers to the declared type (``ros2 param set /controller controller.k_d 60``).

        A value the schema refuses is kept back with the schema's reason, which
        :meth:`_validate` answers with; rclpy's own checks see the current value, so its range
        message (without units) never comes first."""
        node = self.node
        self._refused = None
        out = []
        for p in params:
            if not node.has_parameter(p.name):
                if not allows_undeclared(node):
                    raise UndeclaredParameter(p.name, node)
                out.append(p)
                continue
            p = coerce(p, node.describe_parameter(p.name).type)
            if p.name in self._specs and self._refused is None:
                spec, default = self._specs[p.name]
                try:
                    check_value(p.name, _plain(p.value), spec, default)
                except ParameterError as err:
                    self._refused = str(err)
                    p = _unchanged(node, p.name)
            out.append(p)
        return out

    def _validate(self, params) -> SetParametersResult:
        if self._refused is not None:
            reason, self._refused = self._refused, None
            return SetParametersResult(successful=False, reason=reason)
        # Declarations come here too: only a change of a declared value is logged.
        self._old = {p.name: _value(self.node, p.name) for p in params if self.node.has_parameter(p.name)}
        why = use_sim_time_change(self.node, params)
        if why:
            return SetParametersResult(successful=False, reason=why)
        changed = {p.name: (list(p.value) if isinstance(p.value, (list, tuple)) or hasattr(p.value, "tolist")
                            else p.value) for p in params if p.name in self._names}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            pending = read_scenario(self.node, self._base, changed)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        for name in changed:
            # A vector sizes state that lives on (7 fuzzy centres against 5 adaptive
            # weights raised IndexError in the next tick): its length is fixed at start-up.
            section, _, field = name.partition(".")
            old = getattr(getattr(self.scenario, section, None), field, None)
            new = getattr(getattr(pending, section, None), field, None)
            if isinstance(old, tuple) and len(new) != len(old):
                return SetParametersResult(successful=False, reason=(
                    f"{name} = {list(new)!r} has length {len(new)}: allowed length {len(old)} "
                    "while the node runs"))
        self._pending = pending
        return SetParametersResult(successful=True)

    def _apply(self, params) -> None:
        for p in params:
            if p.name in self._old:
                self.node.get_logger().info(f"parameter {p.name} set: {self._old[p.name]!r} -> "
                                            f"{_plain(p.value)!r}")
        self._old = {}
        if self._pending is None or not any(p.name in self._names for p in params):
            return
        self.scenario, self._pending = self._pending, None
        if self._on_change is not None:
            self._on_change(self.scenario)

