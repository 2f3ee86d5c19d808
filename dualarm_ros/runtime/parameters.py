"""Parameters from the one schema: every node declares the whole scenario.

Every node declares the whole scenario as ROS parameters, generated from
:mod:`dualarm_sim.params`: ``scenario`` (a name in ``config/scenarios`` or a YAML path)
gives the defaults and the number of arms; then ``<section>.<name>`` for every field
(``controller.K_I``, ``sim.dt``, ...) and ``arm<i>.<name>`` per arm, each with a
descriptor holding its description, units, range and source. One params file (with the
``/**:`` wildcard) therefore configures the whole graph, and a value set at run time is
validated by the same dataclasses as in the library.
"""

from __future__ import annotations

import dataclasses
import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from dualarm_sim.errors import ParameterError
from dualarm_sim.params import SECTIONS, ArmParams, Scenario, load_scenario, scenario_from_dict, scenario_to_dict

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
    for section in SECTIONS:
        for f in _fields(SECTIONS[section]):
            _declare(node, f"{section}.{f.name}", getattr(getattr(base, section), f.name),
                     f.metadata["spec"], section not in dynamic_sections)
    for i, arm in enumerate(base.arms):
        for f in _fields(ArmParams):
            _declare(node, f"arm{i + 1}.{f.name}", getattr(arm, f.name), f.metadata["spec"], True)
    return read_scenario(node, base)


def _value(node, name: str):
    try:
        v = node.get_parameter(name).value
    except ParameterUninitializedException:
        return []
    return list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v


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


class ScenarioParameters:
    """Declares the scenario, validates every run-time change through the schema.

    ``on_change(new_scenario)`` is called after a change was accepted.
    """

    def __init__(self, node, dynamic_sections: tuple[str, ...] = (), on_change=None):
        self.node = node
        self.scenario = declare_scenario(node, dynamic_sections)
        self._base = self.scenario
        self._names = {n for n in node._parameters if "." in n or n == "method"}
        self._pending = None
        self._on_change = on_change
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _validate(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "use_sim_time" and p.value != self.node.get_parameter("use_sim_time").value:
                # rclpy leaves it writable; switching clocks mid-run made a sim-clock
                # reference build one window of ~1.8e12 knots (memory growing ~65 MB/s).
                return SetParametersResult(successful=False, reason=(
                    f"use_sim_time = {p.value!r}: it cannot change while the node runs (allowed: "
                    f"{self.node.get_parameter('use_sim_time').value!r}, as started)"))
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
        if self._pending is None or not any(p.name in self._names for p in params):
            return
        self.scenario, self._pending = self._pending, None
        if self._on_change is not None:
            self._on_change(self.scenario)

