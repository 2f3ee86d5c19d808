"""The schema's machinery: a parameter's spec (units, bounds, source), its check, and the
frozen dataclass every section of the schema is (:mod:`.params` declares the sections).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from dualarm_sim.errors import ParameterError


@dataclass(frozen=True)
class Spec:
    """Metadata of one parameter: what the ROS descriptor and the docs show."""

    units: str
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] | None = None
    length: int | None = None  # fixed vector length, or None for a scalar / free length
    source: str = "our choice"
    allowed: str | None = None  # the allowed values in words, where lo/hi cannot say it (a path, per component)

    def range_text(self) -> str:
        if self.allowed is not None:
            return self.allowed
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"{'(' if (self.lo_open or self.lo is None) else '['}{lo}, {hi}{')' if self.hi is None else ']'}"


def param(default: Any, units: str, description: str, *, lo=None, hi=None, lo_open=False,
          choices=None, length=None, source="our choice", allowed=None) -> Any:
    """Declare a dataclass field with its :class:`Spec`."""
    spec = Spec(units, description, lo, hi, lo_open, tuple(choices) if choices else None, length, source, allowed)
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata={"spec": spec})
    return field(default=default, metadata={"spec": spec})


def _check_number(name: str, value: Any, spec: Spec) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} = {value!r} is not a number: allowed {spec.range_text()} {spec.units}")
    try:
        v = float(value)
    except OverflowError:  # an int beyond any float (YAML ints have no bound)
        raise ParameterError(f"{name} = {value!r} is out of range: allowed {spec.range_text()} {spec.units}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {value!r} is not finite: allowed {spec.range_text()} {spec.units}")
    below = spec.lo is not None and (v < spec.lo or (spec.lo_open and v == spec.lo))
    above = spec.hi is not None and v > spec.hi
    if below or above:
        raise ParameterError(f"{name} = {value!r} is out of range: allowed {spec.range_text()} {spec.units}")
    return v


def check_value(name: str, value: Any, spec: Spec, default: Any) -> Any:
    """Validate and normalise one value against its spec; return the stored form."""
    if spec.choices is not None:
        if value not in spec.choices:
            raise ParameterError(f"{name} = {value!r} is not allowed: {spec.range_text()}")
        return value
    if isinstance(default, tuple):
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
            raise ParameterError(f"{name} = {value!r} is not a list: allowed a list of numbers in "
                                 f"{spec.range_text()} {spec.units}")
        values = tuple(_check_number(f"{name}[{i}]", v, spec) for i, v in enumerate(value))
        if spec.length is not None and len(values) != spec.length:
            raise ParameterError(f"{name} = {list(value)!r} has length {len(values)}: "
                                 f"allowed length {spec.length}")
        return values
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {value!r} is not a boolean: allowed true or false")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {value!r} is not a string")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or (isinstance(value, float) and not value.is_integer())):  # inf and NaN too
            raise ParameterError(f"{name} = {value!r} is not an integer: allowed {spec.range_text()} {spec.units}")
        _check_number(name, value, spec)
        return int(value)
    return _check_number(name, value, spec)


class Validated:
    """Mixin: validate every field of a frozen dataclass on construction."""

    SECTION = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            spec = f.metadata.get("spec")
            if spec is None:
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            name = f"{self.SECTION}.{f.name}" if self.SECTION else f.name
            object.__setattr__(self, f.name, check_value(name, getattr(self, f.name), spec, default))

    def replace(self, **changes):
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)
