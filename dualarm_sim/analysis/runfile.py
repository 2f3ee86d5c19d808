"""One offline run on disk: a :class:`~dualarm_sim.simulation.simulator.SimResult` saved and read back.

A run directory holds two files:

- ``result.npz``: every array of the result (``t``, ``x``, ``xd``, ``x_d``, ``xd_d``, ``q``,
  ``qd``, ``tau``, ``F_e``, ``F_I``, ``F_Id``, ``s``, ``F_hat``, ``theta``; shapes and units
  as in :class:`~dualarm_sim.simulation.simulator.SimResult`);
- ``summary.json``: ``format`` (:data:`FORMAT`), the scenario's full values
  (``scenario_values``, the YAML layout of ``config/``), the name or file it came from
  (``scenario``), the overrides applied on top of it (``overrides``: ``NAME=VALUE`` texts),
  the figures of merit of :func:`~dualarm_sim.analysis.metrics.summarize_result` and the
  divergence (``diverged``, ``diverged_at_s``, ``cause``).

``python -m dualarm_sim.run`` writes one; ``python -m dualarm_ros.analyze`` compares runs
of this kind with bags and with ``run_all --output`` directories.

>>> import tempfile
>>> from dualarm_sim.params.scenario import load_scenario
>>> from dualarm_sim.simulation.simulator import simulate
>>> res = simulate(load_scenario("paper").with_overrides({"sim.duration": 0.01}))
>>> d = save_result(res, tempfile.mkdtemp(), scenario="paper")
>>> back = load_result(d)
>>> bool((back.x == res.x).all()), back.scenario == res.scenario, back.t.size
(True, True, 10)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dualarm_sim.errors import DualarmError
from dualarm_sim.analysis.metrics import summarize_result
from dualarm_sim.params.scenario import scenario_from_dict, scenario_to_dict
from dualarm_sim.simulation.result import SimResult
from dualarm_sim import json_text

#: ``summary.json``'s ``format``: what a reader checks before it trusts the file's layout.
FORMAT = "dualarm.sim_result/1"

#: The arrays of a result, in the order of :class:`~dualarm_sim.simulation.simulator.SimResult`.
ARRAYS = ("t", "x", "xd", "x_d", "xd_d", "q", "qd", "tau", "F_e", "F_I", "F_Id", "s", "F_hat", "theta")


def save_result(res, out_dir, scenario: str | None = None, overrides=()) -> Path:
    """Write ``result.npz`` and ``summary.json`` of ``res`` into ``out_dir``; return the directory.

    Parameters
    ----------
    res : SimResult
    out_dir : path
        Created when missing.
    scenario : str, optional
        The bundled name or file the run's scenario came from (default: its name).
    overrides : sequence of str
        The ``NAME=VALUE`` overrides applied to it, as the user gave them.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "result.npz", **{name: getattr(res, name) for name in ARRAYS})
    summary = {"format": FORMAT, "clock": "offline", "scenario": scenario or res.scenario.name,
               "overrides": list(overrides), "scenario_values": scenario_to_dict(res.scenario),
               "ticks": int(res.t.size), **summarize_result(res)}
    (out / "summary.json").write_text(json_text.dumps(summary, indent=2) + "\n")
    return out


def is_result(path) -> bool:
    """Whether ``path`` is a run directory of this format (or its ``result.npz``)."""
    d = _directory(path)
    try:
        return json.loads((d / "summary.json").read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def read_summary(path) -> dict:
    """The ``summary.json`` of the run directory ``path``.

    Raises
    ------
    DualarmError
        When it is missing, not JSON or of another format, naming the file.
    """
    f = _directory(path) / "summary.json"
    try:
        summary = json.loads(f.read_text())
    except OSError as err:
        raise DualarmError(f"{f}: cannot read it ({err.strerror or err}): allowed a directory that "
                           "python -m dualarm_sim.run wrote") from err
    except ValueError as err:
        raise DualarmError(f"{f}: not JSON ({err})") from err
    if not isinstance(summary, dict) or summary.get("format") != FORMAT:
        got = summary.get("format") if isinstance(summary, dict) else type(summary).__name__
        raise DualarmError(f"{f}: format = {got!r}: allowed {FORMAT!r}")
    return summary


def load_result(path):
    """The :class:`~dualarm_sim.simulation.simulator.SimResult` saved in the run directory ``path``."""
    d = _directory(path)
    summary = read_summary(d)
    sc = scenario_from_dict(summary["scenario_values"], str(summary.get("scenario", "scenario")))
    try:
        with np.load(d / "result.npz") as z:
            missing = [n for n in ARRAYS if n not in z.files]
            if missing:
                raise DualarmError(f"{d / 'result.npz'}: no array {', '.join(missing)}")
            arrays = {n: z[n] for n in ARRAYS}
    except OSError as err:
        raise DualarmError(f"{d / 'result.npz'}: cannot read it ({err})") from err
    return SimResult(sc, **arrays, diverged=bool(summary.get("diverged")),
                     diverged_at=summary.get("diverged_at_s"), cause=summary.get("cause"),
                     wall_time=float(summary.get("wall_time_s") or 0.0))


def _directory(path) -> Path:
    p = Path(path)
    return p.parent if p.name == "result.npz" else p


__all__ = ["FORMAT", "ARRAYS", "save_result", "is_result", "read_summary", "load_result"]
