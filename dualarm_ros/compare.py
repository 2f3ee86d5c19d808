"""Several runs side by side: ``python -m dualarm_ros.analyze RUN1 RUN2 ... -o DIR``.

A run is any of:

- a bag (a directory or one ``.mcap`` file), analysed as alone
  (:func:`dualarm_ros.analysis.analyze`);
- an offline run, the directory ``python -m dualarm_sim.run`` writes
  (:mod:`dualarm_sim.analysis.runfile`);
- a live run's outputs, the directory ``run_all --output`` writes (``summary.json`` and
  ``run.npz``: the tracking and internal-force errors and the torques per plant tick; x_d
  and F_Id are evaluated again from the scenario the summary records).

Each becomes a :class:`~dualarm_sim.analysis.run_arrays.RunArrays`. The comparison is one table with
a column per run (``compare.md``, ``compare.json``) and the paper's figures with every run
overlaid (:func:`dualarm_sim.drawing.figures.paper_figures`). A run is named after its directory,
its scenario, what differs from it and its clock; a bag's scenario is the recording's
(:func:`dualarm_sim.recordings.scenario.recorded_scenario`).
"""

from __future__ import annotations

import json
from pathlib import Path

from dualarm_sim.recordings.paths import looks_like_bag
from dualarm_sim.recordings.scenario import recorded_scenario
from dualarm_sim.analysis.run_arrays import RunArrays
from dualarm_sim.analysis.metrics import absent_note
from dualarm_sim import json_text

#: The rows of the table: the summary's figures of merit, then loss and timing.
ROWS = (("mse", "m^2 (x, y) at the paper's instants"), ("settling_time_s", "s (x, y)"),
        ("rmse_m", "m (x, y), t >= 1 s"), ("internal_force_error_rms_N", "N, t >= 1 s"),
        ("internal_force_error_max_N", "N, t >= 1 s"), ("chattering_Nm", "N*m"), ("effort_rms_Nm", "N*m"),
        ("ticks", "control ticks"), ("duration_s", "s of plant time"))


def _label(path: Path, name, sets, clock: str) -> str:
    """``name (scenario; overrides; clock)``."""
    return f"{Path(path).name} ({Path(str(name)).stem}{'; ' + ', '.join(sets) if sets else ''}; {clock})"


def run_label(rec) -> str:
    """A bag's name: ``bag-name (scenario; K_I=2, ...; sim clock)``, from the recording's scenario."""
    rs = recorded_scenario(rec)
    return _label(rec.path, rs.name, rs.overrides, f"{rec.clock()} clock")


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return ", ".join(_cell(x) for x in v)
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def kind_of(path: Path) -> str | None:
    """``"offline"`` (dualarm_sim.run), ``"run_all"`` (its ``--output``), ``"bag"`` or None."""
    from dualarm_sim.analysis.runfile import is_result

    path = Path(path)
    if is_result(path):
        return "offline"
    if (path / "summary.json").exists() and (path / "run.npz").exists():
        return "run_all"
    return "bag" if looks_like_bag(path) else None


def load_offline(path: Path) -> tuple[str, dict, RunArrays]:
    """(label, summary, arrays) of a run directory of :mod:`dualarm_sim.analysis.runfile`."""
    from dualarm_sim.analysis.runfile import load_result, read_summary

    summary = read_summary(path)
    scenario = summary.get("scenario")
    name = scenario.get("argument") or scenario.get("name") if isinstance(scenario, dict) else scenario
    return _label(path, name, summary.get("overrides", []), "offline"), summary, \
        RunArrays.from_result(load_result(path))


def load_run_all(path: Path) -> tuple[str, dict, RunArrays]:
    """(label, summary, arrays) of a ``run_all --output`` directory."""
    from dualarm_sim.params.scenario import scenario_from_dict
    from dualarm_sim.reference.trajectory import Reference

    summary = json.loads((Path(path) / "summary.json").read_text())
    sc = scenario_from_dict(summary["scenario_values"], "run_all")
    arrays = RunArrays.load(Path(path) / "run.npz").with_reference(Reference(sc.reference))
    scenario = summary.get("scenario", {})
    name = scenario.get("argument") or scenario.get("name") if isinstance(scenario, dict) else scenario
    sets = (summary.get("overrides") or {}).get("set") or []
    return _label(path, name, sets, f"{summary.get('clock')} clock"), summary, arrays


def compare(runs_in: list[Path], out: Path, dt=None, figures: bool = True) -> dict:
    """Analyse every run (bag, offline run or run_all output: :func:`kind_of`), write
    ``compare.json``, ``compare.md`` and the overlaid figures."""
    from .analysis import analyze

    from .captions import caption_info, scenario_of

    runs, arrays, shown = {}, {}, []
    for path in runs_in:
        kind = kind_of(path)
        rec = None
        if kind == "bag":
            summary, arr, rec = analyze(path, dt)
            label = run_label(rec)
        else:
            label, summary, arr = (load_offline if kind == "offline" else load_run_all)(Path(path))
        while label in runs:  # two runs of the same name
            label += "'"
        runs[label] = summary
        arrays[label] = arr
        clock = {"bag": f"{rec.clock()} clock (recorded)" if rec else "", "offline": "offline simulation",
                 "run_all": f"{summary.get('clock')} clock (ROS graph)"}[kind]
        shown.append((label, *scenario_of(Path(path), kind, rec), clock))
    out.mkdir(parents=True, exist_ok=True)
    table = {label: {key: s.get(key) for key, _ in ROWS} for label, s in runs.items()}
    (out / "compare.json").write_text(json_text.dumps({"runs": table, "bags": [str(b) for b in runs_in],
                                                  "kinds": [kind_of(b) for b in runs_in]}, indent=2,
                                                 default=float) + "\n")
    labels = list(runs)
    lines = ["# Runs compared", "", "| figure | units | " + " | ".join(f"`{lab}`" for lab in labels) + " |",
             "|---|---|" + "---|" * len(labels)]
    for key, units in ROWS:
        lines.append(f"| {key} | {units} | " + " | ".join(_cell(table[lab][key]) for lab in labels) + " |")
    notes = [f"`{lab}`: {note}" for lab in labels  # why a short run's cells are "-"
             if (note := absent_note([{**table[lab], "diverged": bool(runs[lab].get("diverged"))}],
                                     float(table[lab].get("duration_s") or 0.0)))]
    lines += [""] + notes if notes else []
    (out / "compare.md").write_text("\n".join(lines) + "\n")
    written = ["compare.json", "compare.md"]
    if figures and all(a.size for a in arrays.values()):
        from dualarm_sim.drawing.figures import paper_figures

        written += [p.name for p in paper_figures(arrays, out, caption_info(shown))]
    return {"labels": labels, "table": table, "written": written, "text": "\n".join(lines)}
