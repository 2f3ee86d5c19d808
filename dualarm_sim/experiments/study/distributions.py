"""How one parameter of a study varies: a grid of values, or a random distribution
(``uniform``, ``loguniform``, ``normal`` with optional ``min``/``max`` clipping, ``choice``),
parsed from its ``vary`` entry with every problem one line (:func:`parse_dist`) and the values
it can reach checked against the one schema.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from dualarm_sim.params.scenario import SECTIONS, ArmParams, Scenario, check_overrides, parameter_names, suggest

#: Distribution names, and the extra keys each accepts beside its own.
RANDOM = ("uniform", "loguniform", "normal", "choice")
DISTRIBUTIONS = ("grid",) + RANDOM
EXTRA_KEYS = {"normal": ("min", "max")}
#: Set per run from ``seed`` and the run index, so never varied or set by a spec.
SEED_PARAMETER = "sim.seed"


@dataclass(frozen=True)
class Dist:
    """How one parameter varies: a grid of values or a random distribution.

    Attributes
    ----------
    name : str
        The dotted parameter name (``controller.K_I``).
    kind : str
        One of :data:`DISTRIBUTIONS`.
    args : tuple
        The grid or choice values, or the two numbers of uniform/loguniform (lo, hi) and
        normal (mean, std).
    lo, hi : float or None
        Clipping of a normal draw.
    integer : bool
        The parameter is an integer: random draws are rounded.
    """

    name: str
    kind: str
    args: tuple
    lo: float | None = None
    hi: float | None = None
    integer: bool = False

    @property
    def key(self) -> int:
        """The stream key of this parameter's draws: CRC-32 of its name."""
        return zlib.crc32(self.name.encode())

    def draw(self, rng: np.random.Generator) -> Any:
        """One random value from ``rng`` (not for a grid)."""
        k = self.kind
        if k == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        if k == "uniform":
            v = float(rng.uniform(*self.args))
        elif k == "loguniform":
            v = float(math.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]))))
        else:  # normal
            v = float(rng.normal(*self.args))
            v = max(v, self.lo) if self.lo is not None else v
            v = min(v, self.hi) if self.hi is not None else v
        return int(round(v)) if self.integer else v

    def bounds(self) -> list[Any]:
        """The values a draw can reach at its ends (or all values of a grid/choice): what the
        schema checks before any draw."""
        if self.kind in ("grid", "choice"):
            return list(self.args)
        if self.kind == "normal":
            return [v for v in (self.lo, self.hi) if v is not None]
        return list(self.args)


def _schema_default(name: str, k: int) -> Any:
    """The schema default of a dotted parameter (what tells an integer from a float)."""
    if name == "method":
        return "fuzzy_smc"
    section, _, fname = name.partition(".")
    cls = ArmParams if section.startswith("arm") else SECTIONS.get(section)
    for f in dataclasses.fields(cls) if cls else ():
        if f.name == fname:
            return f.default if f.default is not dataclasses.MISSING else f.default_factory()
    return None


def parse_dist(name: str, entry: Any, base: Scenario, problems: list) -> Dist | None:
    """One ``vary`` entry parsed; its problems appended (spec errors and the schema's)."""
    where = f"vary.{name}"
    if name == SEED_PARAMETER:
        problems.append(f"{where}: the noise seed is set per run from seed and the run index; allowed: "
                        f"another parameter")
        return None
    if name not in parameter_names(base.k):
        problems.append(f"{where}: {name} is not a parameter{suggest(name, parameter_names(base.k))}")
        return None
    if not isinstance(entry, Mapping):
        problems.append(f"{where} = {entry!r} is not a distribution: allowed a mapping with one of "
                        f"{', '.join(DISTRIBUTIONS)}, e.g. {{uniform: [1.0, 4.0]}}")
        return None
    kinds = [k for k in entry if k in DISTRIBUTIONS]
    unknown = [str(k) for k in entry if k not in DISTRIBUTIONS and k not in ("min", "max")]
    if unknown or len(kinds) != 1:
        what = (f"{unknown[0]!r} is not a distribution{suggest(unknown[0], DISTRIBUTIONS)}" if unknown
                else f"{'no' if not kinds else 'more than one'} distribution ({', '.join(kinds) or 'none'})")
        problems.append(f"{where}: {what} (allowed exactly one of {', '.join(DISTRIBUTIONS)})")
        return None
    kind = kinds[0]
    extra = [str(k) for k in entry if k in ("min", "max")]
    if extra and kind not in EXTRA_KEYS:
        problems.append(f"{where}: {', '.join(extra)} applies to normal only, not {kind}: allowed "
                        f"bounds inside the {kind} itself")
        return None
    args = entry[kind]
    if not isinstance(args, (list, tuple)) or not args:
        problems.append(f"{where}.{kind} = {args!r} is not a list: allowed a non-empty list"
                        f"{' [lo, hi]' if kind in ('uniform', 'loguniform') else ' [mean, std]' if kind == 'normal' else ''}")
        return None
    args = tuple(args)
    default = _schema_default(name, base.k)
    integer = isinstance(default, int) and not isinstance(default, bool)
    lo, hi = entry.get("min"), entry.get("max")
    if kind in ("uniform", "loguniform", "normal"):
        bad = _bad_numbers(kind, args, lo, hi)
        if bad:
            problems.append(f"{where}.{kind} = {list(args)!r}{bad}")
            return None
    d = Dist(name, kind, args, None if lo is None else float(lo), None if hi is None else float(hi), integer)
    for v in d.bounds():
        v = int(round(v)) if integer and kind not in ("grid", "choice") else v
        _, errs = check_overrides(base, {name: v})
        problems += [f"{where}: {e}" for e in errs]
    return d


def _bad_numbers(kind, args, lo, hi) -> str:
    """Why the numbers of a uniform/loguniform/normal entry are wrong, or ""."""
    nums = [a for a in (*args, lo, hi) if a is not None]
    if len(args) != 2 or any(isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a)
                             for a in nums):
        return f" (min {lo!r}, max {hi!r})" * (lo is not None or hi is not None) + \
            f": allowed two finite numbers {'[mean, std]' if kind == 'normal' else '[lo, hi]'}"
    a, b = args
    if kind == "normal":
        if b < 0:
            return f": std {b:g} is negative: allowed std >= 0"
        if lo is not None and hi is not None and lo > hi:
            return f" with min {lo:g} > max {hi:g}: allowed min <= max"
        return ""
    if not a < b:
        return f": lo {a:g} >= hi {b:g}: allowed lo < hi"
    if kind == "loguniform" and a <= 0:
        return f": lo {a:g} <= 0: allowed 0 < lo < hi"
    return ""
