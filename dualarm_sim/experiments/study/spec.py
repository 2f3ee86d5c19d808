"""A study's spec: which scenario, which parameters vary and how, and every run's values.

A spec is a YAML mapping (``config/studies/*.yaml`` holds the bundled ones)::

    scenario: paper            # a bundled name or a scenario file
    duration: 10.0             # s, simulated per run
    samples: 1000              # random draws per grid point (ignored for a pure grid)
    seed: 1
    set:                       # fixed overrides applied to every run (optional)
      controller.model_object_mass: 2.0
    vary:
      object.mass: {uniform: [1.0, 4.0]}
      friction.viscous: {normal: [0.1, 0.05], min: 0.0}
      sim.wrench_delay_steps: {grid: [1, 2, 3]}
      controller.K_I: {choice: [0.5, 5.0]}

``grid`` entries form a full factorial; the random entries (``uniform``, ``loguniform``,
``normal`` with optional ``min``/``max`` clipping, ``choice``) are drawn ``samples`` times
for each grid point. Run ``r`` is grid point ``r // samples`` and draw ``r % samples``.
Each draw comes from its own generator, ``numpy.random.default_rng([seed, draw, key])``
with ``key`` the CRC-32 of the parameter's name (0 for the noise seed ``sim.seed``), so

- a run's values follow from ``seed`` and its run index alone: not from the scheduling,
  the worker count or the engine;
- the grid points see the same draws (common random numbers: a map's cells differ by
  their grid values only), and adding a parameter to ``vary`` leaves the others' draws.

An integer parameter (``sim.wrench_delay_steps``) takes a random draw rounded to the
nearest integer. Every value of every run is checked against the one schema
(:mod:`dualarm_sim.params.scenario`) before anything runs; :func:`load_spec` raises
:class:`SpecError` with one line per problem.

>>> spec = spec_from_dict({"scenario": "paper", "duration": 0.5, "samples": 2, "seed": 3,
...                        "vary": {"controller.K_I": {"grid": [0.5, 5.0]},
...                                 "object.mass": {"uniform": [1.0, 4.0]}}})
>>> spec.n_runs, [round(spec.values(r)["object.mass"], 3) for r in range(4)]
(4, [3.376, 3.081, 3.376, 3.081])
>>> spec.values(2)["controller.K_I"], spec.values(2) == spec.values(2)
(5.0, True)
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from dualarm_sim.errors import DualarmError, ParameterError
from dualarm_sim.experiments.study.distributions import SEED_PARAMETER, Dist, parse_dist  # noqa: F401 (Dist)
from dualarm_sim.model.engines import engine_error
from dualarm_sim.params.bundled import bundled_names, find_file
from dualarm_sim.params.scenario import Scenario, check_overrides, load_scenario, scenario_to_dict, suggest

#: The keys of a spec, and which of them are required.
KEYS = ("name", "description", "scenario", "duration", "samples", "seed", "set", "vary", "maps")
REQUIRED = ("scenario", "duration", "vary")
#: Keys that shape the report, not the rows: a spec may change them and resume.
REPORT_ONLY = ("name", "description", "maps")
#: At most this many runs per study (a typo such as ``samples: 1e9`` fails here, not later).
MAX_RUNS = 1_000_000


def determining(raw: Mapping) -> dict:
    """The keys of a spec that determine its rows (all but :data:`REPORT_ONLY`)."""
    return {k: v for k, v in raw.items() if k not in REPORT_ONLY}


class SpecError(DualarmError, ValueError):
    """A spec is invalid; ``problems`` holds one line per problem (also the message)."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = list(problems)


@dataclass(frozen=True)
class StudySpec:
    """A parsed, validated study.

    Attributes
    ----------
    name : str
    scenario : str
        The scenario as the spec names it (bundled name or file).
    base : Scenario
        That scenario with ``duration`` and the ``set`` overrides applied.
    duration : float, s
    samples : int
        Random draws per grid point (1 for a pure grid).
    seed : int
    fixed : dict
        The ``set`` overrides.
    vary : tuple of Dist
        In the spec's order.
    raw : dict
        The spec as read (for ``summary.json`` and the resume check).
    """

    name: str
    scenario: str
    base: Scenario
    duration: float
    samples: int
    seed: int
    fixed: dict
    vary: tuple
    raw: dict = field(default_factory=dict)
    description: str = ""

    @property
    def grid(self) -> tuple:
        return tuple(d for d in self.vary if d.kind == "grid")

    @property
    def random(self) -> tuple:
        return tuple(d for d in self.vary if d.kind != "grid")

    @property
    def n_grid(self) -> int:
        return math.prod(len(d.args) for d in self.grid)

    @property
    def n_runs(self) -> int:
        return self.n_grid * self.samples

    @property
    def names(self) -> list[str]:
        """The varied parameters' dotted names, in the spec's order."""
        return [d.name for d in self.vary]

    def grid_point(self, run: int) -> dict:
        """The grid values of run ``run`` (the last grid entry varies fastest)."""
        g = run // self.samples
        out = {}
        for d in reversed(self.grid):
            g, i = divmod(g, len(d.args))
            out[d.name] = d.args[i]
        return out

    def values(self, run: int) -> dict:
        """Every varied parameter's value in run ``run``, in the spec's order."""
        if not 0 <= run < self.n_runs:
            raise SpecError([f"run = {run} is out of range: allowed 0 to {self.n_runs - 1} "
                             f"(the study has {self.n_runs} runs)"])
        draw = run % self.samples
        grid = self.grid_point(run)
        return {d.name: grid[d.name] if d.kind == "grid"
                else d.draw(np.random.default_rng([self.seed, draw, d.key])) for d in self.vary}

    def noise_seed(self, run: int) -> int:
        """The run's ``sim.seed`` (sensor noise), from ``seed`` and the draw index alone."""
        rng = np.random.default_rng([self.seed, run % self.samples, 0])
        return int(rng.integers(0, 2**31 - 1))

    def overrides(self, run: int) -> dict:
        """The overrides that make run ``run`` from :attr:`base`: its values and noise seed."""
        return {**self.values(run), SEED_PARAMETER: self.noise_seed(run)}

    def fingerprint(self) -> str:
        """A hash of what determines the results: the spec (less what only names or draws
        them, :data:`REPORT_ONLY`) and the resolved base scenario."""
        text = json.dumps({"spec": determining(self.raw), "base": scenario_to_dict(self.base)}, sort_keys=True,
                          default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------ finding and reading


def bundled_studies() -> list[str]:
    """The names of the studies shipped in ``config/studies/``."""
    return bundled_names("studies")


def find_spec(path_or_name: str | Path) -> Path:
    """A bare name (no suffix) is ``config/studies/<name>.yaml``; anything else a path
    (as :func:`~dualarm_sim.params.scenario.load_scenario` finds scenarios)."""
    try:
        return find_file("studies", "study spec", path_or_name)
    except ParameterError as err:
        raise SpecError([str(err)]) from None


def load_spec(path_or_name: str | Path) -> StudySpec:
    """Read, parse and validate a spec file or bundled study.

    Raises
    ------
    SpecError
        One line per problem: the spec's own (a missing key, an unknown distribution, bad
        bounds) and every value the schema refuses, with the allowed range.
    """
    import yaml

    p = find_spec(path_or_name)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise SpecError([f"study spec {str(p)!r} is not valid YAML: {' '.join(str(err).split())}"]) from None
    scenario = data.get("scenario") if isinstance(data, Mapping) else None
    if isinstance(scenario, str) and Path(scenario).suffix and not Path(scenario).is_absolute():
        # A scenario file is relative to the spec's directory when it is there.
        beside = p.parent / scenario
        if beside.is_file():
            data = {**data, "scenario": str(beside)}
    return spec_from_dict(data, name=p.stem)


def spec_from_dict(data: Any, name: str = "study") -> StudySpec:
    """Parse and validate a spec mapping; see :func:`load_spec`."""
    if not isinstance(data, Mapping):
        raise SpecError([f"study spec {name!r} = {data!r} is not a mapping: allowed keys "
                         f"{', '.join(KEYS)}"])
    problems = []
    for key in data:
        if key not in KEYS:
            problems.append(f"{key} is not a key of a study spec{suggest(key, KEYS)} "
                            f"(allowed {', '.join(KEYS)})")
    problems += [f"{key} is missing: a study spec needs {', '.join(REQUIRED)}"
                 for key in REQUIRED if key not in data]
    duration = _number(data, "duration", 10.0, problems, lo=0.0, lo_open=True, unit=" s")
    seed = _integer(data, "seed", 0, problems, lo=0)
    samples = _integer(data, "samples", 1, problems, lo=1)
    fixed = _mapping(data, "set", problems)
    vary = _mapping(data, "vary", problems)
    base = None
    scenario = data.get("scenario")
    if "scenario" in data:
        try:
            base = load_scenario(scenario) if isinstance(scenario, str) else None
            if base is None:
                problems.append(f"scenario = {scenario!r} is not a name: allowed a bundled scenario name "
                                f"or a scenario file")
        except DualarmError as err:
            problems.append(f"scenario: {err}")
    if base is not None and duration is not None:
        base = base.with_overrides({"sim.duration": duration})
    dists = []
    if base is not None:
        for key in fixed:
            if key == SEED_PARAMETER:
                problems.append(f"set.{key}: the noise seed is set per run from seed and the run index; "
                                f"allowed: leave it out")
        base, errs = check_overrides(base, {k: v for k, v in fixed.items() if k != SEED_PARAMETER})
        problems += [f"set.{e}" for e in errs]
        for key, entry in vary.items():
            d = parse_dist(str(key), entry, base, problems)
            if d is not None:
                dists.append(d)
    problems += _check_maps(data.get("maps"), [str(k) for k in vary])
    engines = {base.plant.engine} if base is not None else set()
    engines |= {v for d in dists if d.name == "plant.engine" for v in d.args}
    if not problems and "mujoco" in engines:  # one line now, not an error row per run
        why = engine_error(base.with_overrides({"plant.engine": "mujoco"}))
        problems += [f"plant.engine: {why}"] if why else []
    if problems:
        raise SpecError(problems)
    if not any(d.kind != "grid" for d in dists):
        samples = 1  # a pure grid: every run is one grid point
    spec = StudySpec(name=str(data.get("name", name)), scenario=str(scenario), base=base,
                     duration=float(duration), samples=samples, seed=seed, fixed=dict(fixed),
                     vary=tuple(dists), raw=_plain(dict(data)), description=str(data.get("description", "")))
    if spec.n_runs > MAX_RUNS:
        raise SpecError([f"the study has {spec.n_runs} runs (grid {spec.n_grid} x samples {spec.samples}): "
                         f"allowed at most {MAX_RUNS}"])
    _check_draws(spec)
    return spec


def _check_maps(maps, names: list[str]) -> list[str]:
    """Problems of the optional ``maps``: a list of pairs of varied parameters."""
    if maps is None:
        return []
    pairs = maps if isinstance(maps, list) else None
    if pairs is None or not all(isinstance(p, list) and len(p) == 2 for p in pairs):
        return [f"maps = {maps!r} is not a list of pairs: allowed e.g. [[controller.K_I, sim.wrench_delay_steps]]"]
    return [f"maps: {n} is not varied{suggest(n, names)} (allowed {', '.join(names)})"
            for p in pairs for n in p if n not in names]


def _plain(obj):
    """The spec as JSON-able plain data (YAML's tuples and numbers as they came)."""
    return json.loads(json.dumps(obj, default=str))


def _mapping(data: Mapping, key: str, problems: list) -> dict:
    value = data.get(key)
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        problems.append(f"{key} = {value!r} is not a mapping: allowed a mapping of parameter names "
                        f"(e.g. controller.K_I) to {'values' if key == 'set' else 'distributions'}")
        return {}
    return dict(value)


def _number(data, key, default, problems, lo=None, lo_open=False, unit=""):
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or (lo is not None and (v < lo or (lo_open and v == lo))):
        problems.append(f"{key} = {v!r} is out of range: allowed a number {'>' if lo_open else '>='} {lo:g}{unit}")
        return None
    return float(v)


def _integer(data, key, default, problems, lo):
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        problems.append(f"{key} = {v!r} is out of range: allowed an integer >= {lo}")
        return default
    return v


def _check_draws(spec: StudySpec) -> None:
    """Every run's values through the schema; one line per parameter that has bad draws."""
    bad: dict[str, list] = {}
    grid_errs: dict[str, str] = {}
    for gi in range(spec.n_grid):
        run = gi * spec.samples
        _, errs = check_overrides(spec.base, spec.grid_point(run))
        if errs:  # a combination the schema refuses (e.g. cross-checks of a scenario)
            grid_errs.setdefault(errs[0], f"grid point {spec.grid_point(run)}")
    for d in spec.random:
        for draw in range(spec.samples):
            v = d.draw(np.random.default_rng([spec.seed, draw, d.key]))
            _, errs = check_overrides(spec.base, {d.name: v})
            if errs:
                bad.setdefault(d.name, []).append(errs[0])
    problems = [f"vary.{n}: {len(e)} of {spec.samples} draws are refused, e.g. {e[0]}; "
                f"allowed: draws inside the range (clip a normal with min/max)" for n, e in bad.items()]
    problems += [f"vary: {where}: {e}" for e, where in grid_errs.items()]
    if problems:
        raise SpecError(problems)

