"""A scenario: the sections of the schema (:mod:`.sections`) together, one whole experiment;
its YAML form (``config/scenarios/``), read with every unknown name refused and the nearest
valid one suggested; and overrides by name (``controller.K_I=0.5``), as the ROS nodes
declare them.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

from dualarm_sim.errors import ParameterError
# The schema's and the bundled configuration's names, here as before:
from dualarm_sim.params.bundled import CONFIG_DIR, bundled_scenarios, config_dir, ros_params_file  # noqa: F401
from dualarm_sim.params.bundled import find_file
from dualarm_sim.params.plant import PlantParams
from dualarm_sim.params.schema import Spec, Validated, check_value, param  # noqa: F401
from dualarm_sim.params.sections import (PAPER, SECTIONS, ArmParams, BaselineParams, ControllerParams,  # noqa: F401
                                         FrictionParams, GraphParams, InitialState, ObjectParams, ReferenceParams,
                                         RunParams, SimParams, parameter_names, schema_rows)

#: Bounds on the size of a run (ours): its arrays take about 184 + 96 k bytes a tick
#: (measured on simulate's result), so 8 arms and MAX_TICKS ticks are about 3.8 GB at most.
MAX_ARMS, MAX_TICKS = 8, 4_000_000


@dataclass(frozen=True)
class Scenario:
    """A whole experiment: plant, controller, reference, simulation."""

    name: str = "paper"
    arms: tuple = ()
    object: ObjectParams = field(default_factory=ObjectParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    initial: InitialState = field(default_factory=InitialState)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    method: str = "fuzzy_smc"
    controller: ControllerParams = field(default_factory=ControllerParams)
    baseline: BaselineParams = field(default_factory=BaselineParams)
    sim: SimParams = field(default_factory=SimParams)
    graph: GraphParams = field(default_factory=GraphParams)
    plant: PlantParams = field(default_factory=PlantParams)
    description: str = ""

    def __post_init__(self) -> None:
        if not 2 <= len(self.arms) <= MAX_ARMS:
            raise ParameterError(f"arms has {len(self.arms)} entries: allowed 2 to {MAX_ARMS} arms")
        if self.sim.duration / self.sim.dt > MAX_TICKS:
            raise ParameterError(f"sim.duration / sim.dt = {self.sim.duration:g} s / {self.sim.dt:g} s = "
                                 f"{self.sim.duration / self.sim.dt:.3g} ticks: allowed at most {MAX_TICKS:,}")
        if self.method not in ("fuzzy_smc", "baseline"):
            raise ParameterError(f"method = {self.method!r} is not allowed: one of 'fuzzy_smc', 'baseline'")
        k = len(self.arms)
        for label, F in (("reference.F_Id", self.reference.F_Id),
                         ("reference.F_Id_step", self.reference.F_Id_step)):
            if label.endswith("step") and self.reference.F_Id_step_time == 0.0:
                continue
            if len(F) != 2 * k:
                raise ParameterError(f"{label} = {list(F)!r} has length {len(F)}: allowed length "
                                     f"{2 * k} (2 per arm, {k} arms)")
            sx, sy = sum(F[0::2]), sum(F[1::2])
            if abs(sx) > 1e-9 or abs(sy) > 1e-9:
                raise ParameterError(f"{label} = {list(F)!r} is not an internal force: its sum "
                                     f"({sx:g}, {sy:g}) N must be 0 (J_o^T F_Id = 0, eq. 7)")

    @property
    def k(self) -> int:
        return len(self.arms)

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)

    def with_overrides(self, overrides: dict[str, Any]) -> "Scenario":
        """Apply dotted overrides such as ``{"controller.K_I": 0.5, "arm1.base": [0, 0]}``.

        Names are the ROS parameter names (:func:`parameter_names`): ``<section>.<name>``,
        ``arm<i>.<name>`` (``i`` from 1) and ``method``. The first bad one raises
        :class:`ParameterError`; :func:`check_overrides` reports every one.
        """
        sc = self
        for key, value in overrides.items():
            sc = _override(sc, key, value)
        return sc


def _mapping(data, where: str, what: str) -> dict:
    """``data`` as a dict, or a ParameterError naming ``where`` (a YAML list or scalar there)."""
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ParameterError(f"{where} = {data!r} is not a mapping: allowed a mapping of {what}")
    return dict(data)


def _unknown(keys, known) -> list[str]:
    return sorted(str(k) for k in keys if k not in known)  # keys of any type, named as text


def suggest(name: str, known) -> str:
    """``"; did you mean a, b?"`` with the valid names nearest to ``name`` (difflib), or ""."""
    by_lower = {str(k).lower(): str(k) for k in known}
    low = str(name).lower()
    near = difflib.get_close_matches(low, list(by_lower), n=3, cutoff=0.6)
    if near:  # only the nearest: a long shared prefix makes every field of a section "close"
        best = difflib.SequenceMatcher(None, low, near[0]).ratio()
        near = [n for n in near if difflib.SequenceMatcher(None, low, n).ratio() >= best - 0.05]
    return f"; did you mean {', '.join(by_lower[n] for n in near)}?" if near else ""


def _unknown_text(unknown: list[str], known) -> str:
    """Unknown names, each with its nearest valid names."""
    return ", ".join(f"{u}{suggest(u, known)}" for u in unknown)


def _build(cls: type, data: dict | None, where: str):
    data = _mapping(data, where, "parameter names to values")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = _unknown(data, names)
    if unknown:
        raise ParameterError(f"{where}: unknown parameter(s) {_unknown_text(unknown, names)} (allowed "
                             f"{', '.join(sorted(n for n in names if n != 'SECTION'))})")
    try:
        obj = cls(**data)
    except ParameterError as exc:
        raise ParameterError(_rename(str(exc), cls.SECTION, where)) from None
    return obj


def _rename(msg: str, section: str, where: str) -> str:
    """A field's message named by its place, e.g. "arm.base = ..." as "arms[1].base = ..."."""
    if section and msg.startswith(section + ".") and where != section:
        return where + msg[len(section):]
    return msg


_ARM = re.compile(r"arm([1-9][0-9]*)$")


def _override(sc: "Scenario", key: str, value: Any) -> "Scenario":
    """``sc`` with the one override ``key = value``, validated; or a ParameterError."""
    if key == "method":
        return sc.replace(method=value)
    section, _, name = str(key).partition(".")
    arm = _ARM.match(section)
    if arm and int(arm.group(1)) <= sc.k and name in {f.name for f in dataclasses.fields(ArmParams)}:
        i = int(arm.group(1)) - 1
        try:
            new = sc.arms[i].replace(**{name: value})
        except ParameterError as exc:
            raise ParameterError(_rename(str(exc), ArmParams.SECTION, section)) from None
        return sc.replace(arms=sc.arms[:i] + (new,) + sc.arms[i + 1:])
    block = getattr(sc, section, None) if section in SECTIONS else None
    if block is None or name not in {f.name for f in dataclasses.fields(block)}:
        raise ParameterError(f"{key} is not a parameter{suggest(key, parameter_names(sc.k))}")
    return sc.replace(**{section: block.replace(**{name: value})})


def check_overrides(sc: "Scenario", overrides: dict[str, Any]) -> tuple["Scenario", list[str]]:
    """Apply every override that is valid; return the scenario and one message per bad one."""
    errors = []
    for key, value in overrides.items():
        try:
            sc = _override(sc, key, value)
        except ParameterError as exc:
            errors.append(str(exc))
    return sc, errors


def parse_override(text: str) -> tuple[str, Any]:
    """``"controller.K_I=0.5"`` (or ``:=``) as ``("controller.K_I", 0.5)``; the value is read
    as YAML, as ROS reads ``-p name:=value`` (``60`` an int, ``[0, 1]`` a list, ``up`` a string).

    >>> parse_override("controller.k_d=60")
    ('controller.k_d', 60)
    """
    import yaml

    name, sep, raw = str(text).replace(":=", "=", 1).partition("=")
    name = name.strip()
    if not sep or not name:
        raise ParameterError(f"--set {text!r} has no '=': allowed NAME=VALUE, e.g. controller.K_I=0.5")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw  # not YAML: the text itself, which the schema then judges
    return name, value


def scenario_from_dict(data: dict, name: str = "scenario") -> Scenario:
    """Build a validated :class:`Scenario` from a mapping (the YAML layout of ``config/``)."""
    data = _mapping(data, f"scenario {name!r}", "sections (arms, controller, ...)")
    known = set(SECTIONS) | {"arms", "name", "method", "description"}
    unknown = _unknown(data, known)
    if unknown:
        raise ParameterError(f"{name}: unknown section(s) {_unknown_text(unknown, known)} (allowed "
                             f"{', '.join(sorted(known))})")
    arms = data.get("arms") or []
    if not isinstance(arms, (list, tuple)):
        raise ParameterError(f"arms = {arms!r} is not a list: allowed a list of at least 2 arms")
    arms = tuple(_build(ArmParams, a, f"arms[{i}]") for i, a in enumerate(arms))
    sections = {s: _build(cls, data.get(s), s) for s, cls in SECTIONS.items()}
    return Scenario(name=str(data.get("name", name)), arms=arms, method=data.get("method", "fuzzy_smc"),
                    description=str(data.get("description", "")), **sections)


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load a scenario YAML file; a bare name looks in ``config/scenarios/<name>.yaml``."""
    import yaml

    p = find_file("scenarios", "scenario", path_or_name)
    try:
        with p.open(encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise ParameterError(f"scenario file {str(p)!r} is not valid YAML: {err}") from None
    return scenario_from_dict(data, name=p.stem)


def scenario_to_dict(sc: Scenario) -> dict:
    """The inverse of :func:`scenario_from_dict` (tuples become lists)."""
    def plain(obj):
        return {f.name: (list(v) if isinstance(v := getattr(obj, f.name), tuple) else v)
                for f in dataclasses.fields(obj)}
    out = {"name": sc.name, "description": sc.description, "method": sc.method,
           "arms": [plain(a) for a in sc.arms]}
    out.update({s: plain(getattr(sc, s)) for s in SECTIONS})
    return out
