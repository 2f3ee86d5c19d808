"""What the caption under analyze's figures says, as under every other figure set: the
scenario, the controller's gains, the clock and the run (or runs) the figure shows.

A bag's scenario is the recording's (:func:`dualarm_sim.recordings.scenario.recorded_scenario`);
an offline run's or a ``run_all --output``'s is the one its ``summary.json`` holds. The gains
are given when every run shown has the same; the clock when every run ran on the same.

>>> info = caption_info([("a (paper; sim clock)", "paper", None, "sim clock (recorded)")])
>>> info["scenario"], info["run"], info["clock"]
('paper', 'a (paper; sim clock)', 'sim clock (recorded)')
"""

from __future__ import annotations

import json
from pathlib import Path

from dualarm_sim.errors import DualarmError


def scenario_of(path: Path, kind: str, rec=None):
    """``(name, Scenario or None)`` of the run at ``path`` of ``kind`` (``"bag"`` with its
    recording ``rec``, ``"offline"`` or ``"run_all"``); the Scenario is None when the run's
    record does not form one."""
    from dualarm_sim.params.scenario import scenario_from_dict

    try:
        if kind == "bag":
            from dualarm_sim.recordings.scenario import recorded_scenario

            rs = recorded_scenario(rec)
            return Path(str(rs.name)).stem, rs.scenario
        summary = json.loads((Path(path) / "summary.json").read_text())
        given = summary.get("scenario")
        name = (given.get("argument") or given.get("name")) if isinstance(given, dict) else given
        return Path(str(name or "?")).stem, scenario_from_dict(summary["scenario_values"], str(name or "run"))
    except (DualarmError, KeyError, TypeError, ValueError, OSError):
        return "?", None


def caption_info(runs) -> dict:
    """The caption's info (:func:`dualarm_sim.drawing.figures.caption`) of the figures of
    ``runs``: ``(label, scenario name, Scenario or None, clock)`` per run, in legend order."""
    from dualarm_sim.drawing.figures import figure_info

    runs = list(runs)
    names = list(dict.fromkeys(name for _, name, _, _ in runs))
    info = {"scenario": ", ".join(names), "run": "; ".join(label for label, _, _, _ in runs)}
    scenarios = [sc for _, _, sc, _ in runs]
    if scenarios and all(sc is not None for sc in scenarios):
        each = [figure_info(sc) for sc in scenarios]
        if all(i["gains"] == each[0]["gains"] for i in each):
            info["gains"] = each[0]["gains"]
        if all(i["dt_s"] == each[0]["dt_s"] for i in each):
            info["dt_s"] = each[0]["dt_s"]
        if len(scenarios) == 1:
            info["F_Id"] = each[0]["F_Id"]
    clocks = {clock for _, _, _, clock in runs}
    if len(clocks) == 1:
        info["clock"] = clocks.pop()
    return info
