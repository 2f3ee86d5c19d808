"""Foxglove parameter names and values to and from ROS (:mod:`.parameters` answers the requests).

A Foxglove parameter name is the node's fully qualified name, a dot, and the ROS
parameter's name, as foxglove_bridge names them (``/controller.controller.K_I``). A value
goes to JSON as the Foxglove protocol gives it (byte arrays as base64), and comes back as
the ROS type the parameter has now: a whole number sent for a floating-point parameter is
set as that float.
"""

from __future__ import annotations

import base64
import math


class ParameterNameError(ValueError):
    """A Foxglove parameter name that names no node (``/node.param`` expected)."""


def split_name(qualified: str) -> tuple[str, str]:
    """``/controller.controller.K_I`` -> ``('/controller', 'controller.K_I')``.

    >>> split_name("/controller.controller.K_I")
    ('/controller', 'controller.K_I')
    >>> split_name("/ns/plant.sim.dt")
    ('/ns/plant', 'sim.dt')
    >>> split_name("controller.K_I")
    Traceback (most recent call last):
    ...
    dualarm_ros.foxglove.param_values.ParameterNameError: parameter name 'controller.K_I' names no node: expected /<node>.<parameter>, e.g. /controller.controller.K_I
    """
    node, sep, param = qualified.partition(".")
    if not (node.startswith("/") and sep and param and len(node) > 1):
        raise ParameterNameError(f"parameter name {qualified!r} names no node: expected /<node>.<parameter>, "
                                 "e.g. /controller.controller.K_I")
    return node, param


def schema_parameter(name: str) -> bool:
    """Whether ``name`` is a parameter of the one schema (``dualarm_sim.params.scenario``): ``method``,
    ``<section>.<field>`` or ``arm<i>.<field>``, as the nodes declare them.

    >>> schema_parameter("controller.K_I"), schema_parameter("arm3.base"), schema_parameter("method")
    (True, True, True)
    >>> schema_parameter("use_sim_time"), schema_parameter("arm0.base"), schema_parameter("controller.nope")
    (False, False, False)
    """
    import dataclasses
    import re

    from dualarm_sim.params.scenario import SECTIONS, ArmParams

    section, _, field = name.partition(".")
    if name == "method":
        return True
    cls = ArmParams if re.fullmatch(r"arm[1-9][0-9]*", section) else SECTIONS.get(section)
    return cls is not None and field in {f.name for f in dataclasses.fields(cls)}


def qualify(node: str, param: str) -> str:
    """The Foxglove name of ``param`` on ``node`` (the inverse of :func:`split_name`)."""
    return f"{node}.{param}"


def to_json(name: str, value) -> dict | None:
    """The protocol's parameter object for an ``rcl_interfaces/msg/ParameterValue``; None if
    it has no value. Types as the sdk writes them: ``float64``, ``float64_array`` and
    ``byte_array`` (base64) say so, the others are plain JSON; a non-finite float is null.

    >>> from rcl_interfaces.msg import ParameterValue
    >>> to_json("/controller.controller.K_I", ParameterValue(type=3, double_value=7.0))
    {'name': '/controller.controller.K_I', 'value': 7.0, 'type': 'float64'}
    >>> to_json("/reference.scenario", ParameterValue(type=4, string_value="paper"))
    {'name': '/reference.scenario', 'value': 'paper'}
    """
    from rcl_interfaces.msg import ParameterType as T

    def f(x):
        x = float(x)
        return x if math.isfinite(x) else None

    t = value.type
    if t == T.PARAMETER_DOUBLE:
        return {"name": name, "value": f(value.double_value), "type": "float64"}
    if t == T.PARAMETER_DOUBLE_ARRAY:
        return {"name": name, "value": [f(v) for v in value.double_array_value], "type": "float64_array"}
    if t == T.PARAMETER_BYTE_ARRAY:
        raw = bytes(b[0] if isinstance(b, bytes) else b for b in value.byte_array_value)
        return {"name": name, "value": base64.b64encode(raw).decode(), "type": "byte_array"}
    native = {T.PARAMETER_BOOL: lambda: bool(value.bool_value),
              T.PARAMETER_INTEGER: lambda: int(value.integer_value),
              T.PARAMETER_STRING: lambda: str(value.string_value),
              T.PARAMETER_BOOL_ARRAY: lambda: [bool(v) for v in value.bool_array_value],
              T.PARAMETER_INTEGER_ARRAY: lambda: [int(v) for v in value.integer_array_value],
              T.PARAMETER_STRING_ARRAY: lambda: [str(v) for v in value.string_array_value]}.get(t)
    return {"name": name, "value": native()} if native else None


def from_json(param: dict):
    """The Python value a client's parameter object carries (``byte_array``: its bytes).

    >>> from_json({"name": "/n.p", "value": "AAE=", "type": "byte_array"}), from_json({"name": "/n.p", "value": 7})
    (b'\\x00\\x01', 7)
    """
    value, kind = param.get("value"), param.get("type")
    if kind == "byte_array" and isinstance(value, str):
        return base64.b64decode(value)
    if kind == "float64" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind == "float64_array" and isinstance(value, list):
        return [float(v) for v in value]
    return value


def to_ros(value, current_type: int):
    """An ``rcl_interfaces/msg/ParameterValue`` for a client's ``value``.

    The current type decides between an integer and a float, so ``60`` sets a float
    parameter to ``60.0``; any other mismatch is left to the node, which refuses it.
    """
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue

    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = T.PARAMETER_BOOL, value
    elif isinstance(value, int) and current_type != T.PARAMETER_DOUBLE:
        v.type, v.integer_value = T.PARAMETER_INTEGER, value
    elif isinstance(value, (int, float)):
        v.type, v.double_value = T.PARAMETER_DOUBLE, float(value)
    elif isinstance(value, str):
        v.type, v.string_value = T.PARAMETER_STRING, value
    elif isinstance(value, (bytes, bytearray)):
        v.type, v.byte_array_value = T.PARAMETER_BYTE_ARRAY, [bytes([b]) for b in value]
    elif isinstance(value, list):
        _array(v, value, current_type)
    else:
        raise ValueError(f"a value of type {type(value).__name__} cannot be a ROS parameter")
    return v


def _array(v, items: list, current_type: int) -> None:
    from rcl_interfaces.msg import ParameterType as T

    if current_type == T.PARAMETER_DOUBLE_ARRAY or any(isinstance(x, float) for x in items):
        v.type, v.double_array_value = T.PARAMETER_DOUBLE_ARRAY, [float(x) for x in items]
    elif all(isinstance(x, bool) for x in items):
        v.type, v.bool_array_value = T.PARAMETER_BOOL_ARRAY, items
    elif all(isinstance(x, int) for x in items):
        v.type, v.integer_array_value = T.PARAMETER_INTEGER_ARRAY, items
    else:
        v.type, v.string_array_value = T.PARAMETER_STRING_ARRAY, [str(x) for x in items]
