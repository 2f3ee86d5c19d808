"""Several runs side by side: ``python -m dualarm_ros.analyze RUN1 RUN2 ... -o DIR``.

A run is any of:

- a bag (a directory with ``metadata.yaml``), analysed as alone
  (:func:`dualarm_ros.analysis.analyze`);
- an offline run, the directory ``python -m dualarm_sim.run`` writes
  (:mod:`dualarm_sim.runfile`);
- a live run's outputs, the directory ``run_all --output`` writes (``summary.json`` and
  ``run.npz``: the tracking and internal-force errors and the torques per plant tick; x_d
  and F_Id are evaluated again from the scenario the summary records).

The comparison is one table with a column per run (``compare.md``, ``compare.json``) and
the paper's figures with every run overlaid (:func:`dualarm_sim.figures.paper_figures`).
A run is named after its directory, its scenario, the overrides it ran with and its clock
(for a bag without run_all's record: what the controller declared on ``/parameter_events``
that differs from the scenario).
"""

from __future__ import annotations

import json
from pathlib import Path

from dualarm_sim.metrics import absent_note

#: The rows of the table: the summary's figures of merit, then loss and timing.
ROWS = (("mse", "m^2 (x, y) at the paper's instants"), ("settling_time_s", "s (x, y)"),
        ("rmse_m", "m (x, y), t >= 1 s"), ("internal_force_error_rms_N", "N, t >= 1 s"),
        ("internal_force_error_max_N", "N, t >= 1 s"), ("chattering_Nm", "N*m"), ("effort_rms_Nm", "N*m"),
        ("ticks", "control ticks"), ("duration_s", "s of plant time"))


def run_label(bag: Path, msgs: dict) -> str:
    """``bag-name (scenario; K_I=2, ...)``: the run's scenario and what differs from it.

    From run_all's record in the bag's metadata (``dualarm.run``) when there is one, else
    from the parameters the controller declared on ``/parameter_events``."""
    from dualarm_sim.params import load_scenario, parameter_names

    from .bag.metadata import run_info_of
    from .runtime.parameter_values import python_value

    info = run_info_of(bag)
    if info:
        extra = [*info.get("set", [])] + ([f"params file {Path(info['params_file']).name}"]
                                          if info.get("params_file") else [])
        return (f"{bag.name} ({Path(str(info.get('scenario'))).stem}{'; ' + ', '.join(extra) if extra else ''}; "
                f"{info.get('clock')} clock)")

    declared = {}
    for _log, _pub, _seq, m in msgs.get("/parameter_events", []):
        if m.node.lstrip("/") == "controller":
            declared.update({p.name: python_value(p.value) for p in m.new_parameters})
    name = declared.get("scenario")
    if not name:
        return f"{bag.name} (scenario not recorded)"
    try:
        base = load_scenario(name)
    except Exception:  # a scenario file of another machine: named, not compared
        return f"{bag.name} ({name})"
    from dualarm_sim.params import scenario_to_dict

    flat = {}
    d = scenario_to_dict(base)
    for section, values in d.items():
        if isinstance(values, dict):
            flat.update({f"{section}.{k}": v for k, v in values.items()})
    for i, arm in enumerate(d["arms"]):
        flat.update({f"arm{i + 1}.{k}": v for k, v in arm.items()})
    names = set(parameter_names(base.k))
    diff = []
    for key, value in sorted(declared.items()):
        if key in names and key in flat and value is not None and _differs(value, flat[key]):
            diff.append(f"{key.split('.', 1)[-1] if key.startswith(('controller.', 'baseline.')) else key}={_short(value)}")
    return f"{bag.name} ({name}{'; ' + ', '.join(diff) if diff else ''})"


def _differs(a, b) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return list(a) != list(b) if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) else True
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return abs(float(a) - float(b)) > 1e-12 * max(1.0, abs(float(b)))
    return a != b


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_short(x) for x in v) + "]"
    return str(v)


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return ", ".join(_cell(x) for x in v)
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def kind_of(path: Path) -> str | None:
    """``"bag"``, ``"offline"`` (dualarm_sim.run), ``"run_all"`` (its ``--output``) or None."""
    from dualarm_sim.runfile import is_result

    path = Path(path)
    if (path / "metadata.yaml").exists():
        return "bag"
    if is_result(path):
        return "offline"
    if (path / "summary.json").exists() and (path / "run.npz").exists():
        return "run_all"
    return None


def _label(path: Path, scenario, sets, clock: str) -> str:
    """``name (scenario; overrides; clock)``, as :func:`run_label` names a bag."""
    name = scenario.get("argument") or scenario.get("name") if isinstance(scenario, dict) else scenario
    return f"{path.name} ({Path(str(name)).stem}{'; ' + ', '.join(sets) if sets else ''}; {clock})"


def load_offline(path: Path) -> tuple[str, dict, dict]:
    """(label, summary, figure arrays) of a run directory of :mod:`dualarm_sim.runfile`."""
    from dualarm_sim.figures import result_arrays
    from dualarm_sim.runfile import load_result, read_summary

    summary = read_summary(path)
    res = load_result(path)
    return _label(Path(path), summary.get("scenario"), summary.get("overrides", []), "offline"), summary, \
        result_arrays(res)


def load_run_all(path: Path) -> tuple[str, dict, dict]:
    """(label, summary, figure arrays) of a ``run_all --output`` directory."""
    import numpy as np

    from dualarm_sim.params import scenario_from_dict
    from dualarm_sim.reference import Reference

    summary = json.loads((Path(path) / "summary.json").read_text())
    with np.load(Path(path) / "run.npz") as z:
        t, e, e_FI = z["t"], z["e"], z["e_FI"]
    sc = scenario_from_dict(summary["scenario_values"], "run_all")
    ref = Reference(sc.reference)
    samples = [ref.sample(float(ti)) for ti in t]
    x_d = np.array([r.x for r in samples]).reshape(len(t), 2)
    F_Id = np.array([r.F_Id for r in samples]).reshape(len(t), e_FI.shape[1] if e_FI.ndim == 2 else 0)
    arrays = {"t": t, "x": e + x_d, "x_d": x_d, "e_FI": e_FI, "F_Id": F_Id}
    sets = (summary.get("overrides") or {}).get("set") or []
    return _label(Path(path), summary.get("scenario", {}), sets, f"{summary.get('clock')} clock"), summary, arrays


def compare(bags: list[Path], out: Path, dt=None, figures: bool = True) -> dict:
    """Analyse every run (bag, offline run or run_all output: :func:`kind_of`), write
    ``compare.json``, ``compare.md`` and the overlaid figures."""
    from .analysis import analyze

    runs, arrays = {}, {}
    for bag in bags:
        kind = kind_of(bag)
        if kind == "bag":
            summary, arr, msgs = analyze(bag, dt)
            label = run_label(Path(bag), msgs)
        else:
            label, summary, arr = (load_offline if kind == "offline" else load_run_all)(Path(bag))
        while label in runs:  # two runs of the same name
            label += "'"
        runs[label] = summary
        arrays[label] = arr
    out.mkdir(parents=True, exist_ok=True)
    table = {label: {key: s.get(key) for key, _ in ROWS} for label, s in runs.items()}
    (out / "compare.json").write_text(json.dumps({"runs": table, "bags": [str(b) for b in bags],
                                                  "kinds": [kind_of(b) for b in bags]}, indent=2,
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
    if figures and all(a["t"].size for a in arrays.values()):
        from dualarm_sim.figures import paper_figures

        written += [p.name for p in paper_figures(arrays, out)]
    return {"labels": labels, "table": table, "written": written, "text": "\n".join(lines)}
