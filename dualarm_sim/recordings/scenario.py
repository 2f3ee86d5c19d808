"""The scenario of a recording: what the graph ran with, in one order of precedence.

1. The parameters the node declared on ``/parameter_events`` at start (every node declares
   the whole scenario, so these are the values it ran with, whoever launched it);
2. run_all's record of the run in the bag's metadata (``dualarm.run``: the scenario and
   the ``--set`` overrides, and the duration), for a bag whose recorder missed those events;
3. the scenario the user names (``--scenario``), for a bag that holds neither.

A scenario named by the recording is loaded only if it is one of the bundled scenarios:
data never chooses a file to read. A scenario file named by a recording is not needed in
case 1 (the declared values are complete: they are applied to ``--scenario``), and makes
case 2 fall through to case 3.

The scenario's ``overrides`` are what differs from the scenario it names, as
``section.name=value``, leaving out the run's length and the graph's settings (``sim.duration``,
``graph.*``), which say how the run was made rather than what ran: they name the run in
a comparison.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from dualarm_sim.errors import ParameterError
from dualarm_sim.params.scenario import bundled_scenarios, check_overrides, load_scenario, parameter_names, parse_override, \
    scenario_to_dict
from dualarm_sim.recordings.metadata import run_info

_ARM = re.compile(r"^arm(\d+)\.")


@dataclass(frozen=True)
class RecordedScenario:
    """A recording's scenario, the name it goes by, what differs from that, and where it came from."""

    scenario: object
    name: str
    overrides: tuple[str, ...]
    source: str


def _flat(sc) -> dict:
    d = scenario_to_dict(sc)
    flat = {"method": d["method"]}
    for section, values in d.items():
        if isinstance(values, dict):
            flat.update({f"{section}.{k}": v for k, v in values.items()})
    for i, arm in enumerate(d["arms"]):
        flat.update({f"arm{i + 1}.{k}": v for k, v in arm.items()})
    return flat


def _differs(a, b) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return not (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple))) or list(a) != list(b)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return abs(float(a) - float(b)) > 1e-12 * max(1.0, abs(float(b)))
    return a != b


def _base(name, fallback: str):
    """(the scenario a recording names, if bundled; else ``fallback``'s) and the name it goes by."""
    if isinstance(name, str) and name in bundled_scenarios():
        return load_scenario(name), name
    return load_scenario(fallback), (Path(str(name)).stem if name else fallback)


def _applied(base, values: dict, what: str):
    sc, errors = check_overrides(base, values)
    if errors:
        raise ParameterError(f"{what} do not form a scenario: {errors[0]}")
    return sc


def overrides_of(sc, base) -> tuple[str, ...]:
    """``section.name=value`` of each parameter of ``sc`` that differs from ``base``
    (not ``sim.duration`` and ``graph.*``)."""
    a, b = _flat(sc), _flat(base)
    return tuple(f"{n}={a[n]}" for n in sorted(a) if n in b and n != "sim.duration" and not n.startswith("graph.")
                 and _differs(a[n], b[n]))


def recorded_scenario(rec, node: str = "/controller", fallback: str = "paper") -> RecordedScenario:
    """The scenario ``node`` ran with in ``rec`` (a :class:`~.reader.Recording`), by the order
    of the module docstring; ParameterError if the recorded values do not form one."""
    declared = {n: v for n, v in rec.declared(node).items() if v is not None}
    if "scenario" in declared:
        base, name = _base(declared["scenario"], fallback)
        k = max([int(m[1]) for n in declared if (m := _ARM.match(n))] or [base.k])
        known = set(parameter_names(k))
        values = {n: v for n, v in declared.items() if n in known}
        sc = _applied(base, values, f"the parameters {node} declared on /parameter_events")
        return RecordedScenario(sc, name, overrides_of(sc, base),
                                f"the {len(values)} values {node} declared on the bag's /parameter_events "
                                f"(scenario '{name}')")
    info = run_info(rec.metadata)
    if info and info.get("scenario") in bundled_scenarios():
        base = load_scenario(info["scenario"])
        sets = [str(s) for s in info.get("set") or []]
        try:
            values = dict(parse_override(s) for s in sets)
        except ParameterError as err:
            raise ParameterError(f"run_all's record in the bag: {err}") from None
        if isinstance(info.get("duration_s"), (int, float)) and not isinstance(info["duration_s"], bool):
            values.setdefault("sim.duration", float(info["duration_s"]))
        sc = _applied(base, values, "run_all's recorded --set")
        return RecordedScenario(sc, info["scenario"], overrides_of(sc, base),
                                f"{info['scenario']}{' with ' + ', '.join(sets) if sets else ''} "
                                "(run_all's record in the bag's metadata)")
    sc = load_scenario(fallback)
    return RecordedScenario(sc, Path(str(fallback)).stem, (),
                            f"{fallback} (--scenario: the bag records neither the parameters of {node} "
                            "nor run_all's record)")
