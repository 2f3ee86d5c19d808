"""A study's summary: counts by status, metric distributions, what degrades it, worst runs.

:func:`summarize_study` turns the rows into the mapping written as ``summary.json``, and
:func:`markdown` into ``summary.md``. Quantiles use the project's one definition,
:func:`dualarm_sim.analysis.metrics.percentile`, over the runs of status ``ok`` (a diverged run
has no metrics). Per varied parameter the summary gives

- its effect on divergence: the fraction of runs diverged per value (grid and choice) or
  per quintile of the drawn values (random numbers);
- its effect on each metric: Spearman's rank correlation over the ``ok`` runs (numbers only),
  and the median per value or quintile.

Each worst run comes with the command that simulates it alone, with the paper-style
figures (``--run N``).
"""

from __future__ import annotations

import math
import shlex
from collections import Counter

import numpy as np

from dualarm_sim.analysis.metrics import percentile
from dualarm_sim.experiments.study.results import METRICS, STATUSES

#: The quantiles each metric's distribution reports.
QUANTILES = {"min": 0.0, "p10": 0.1, "p50": 0.5, "p90": 0.9, "p99": 0.99, "max": 1.0}
#: Runs listed per "worst" table.
WORST = 5
#: Quantile bins of a random numeric parameter in the per-parameter tables.
BINS = 5


def worse_mse(row: dict) -> float | None:
    """The worse axis's MSE of a row (m^2), None without metrics."""
    v = [row.get("mse_x1"), row.get("mse_x2")]
    return max(v) if None not in v else None


def rerun_command(spec_arg: str, out: str, run: int) -> str:
    """The command that simulates run ``run`` alone and writes its figures."""
    return (f"python -m dualarm_sim.study {shlex.quote(str(spec_arg))} --run {run} "
            f"-o {shlex.quote(str(out).rstrip('/') + f'/run{run}')}")


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def groups(spec, name: str, rows: list[dict]) -> list[tuple[str, list[dict]]]:
    """Rows grouped by parameter ``name``: per value (grid, choice, or few values), else
    per quantile bin of the values; labels as text."""
    values = [r[name] for r in rows]
    kind = next(d.kind for d in spec.vary if d.name == name)
    distinct = sorted({repr(v) for v in values})
    if kind in ("grid", "choice") or not _numeric(values) or len(distinct) <= BINS:
        by = {}
        for r in rows:
            by.setdefault(repr(r[name]), []).append(r)
        keys = sorted(by, key=lambda k: (by[k][0][name] if _numeric(values) else k))
        return [(_label(by[k][0][name]), by[k]) for k in keys]
    edges = np.quantile(np.asarray(values, dtype=float), np.linspace(0, 1, BINS + 1))
    out = []
    for i in range(BINS):
        lo, hi = edges[i], edges[i + 1]
        sel = [r for r in rows if lo <= r[name] < hi or (i == BINS - 1 and r[name] == hi)]
        out.append((f"[{lo:.3g}, {hi:.3g}{']' if i == BINS - 1 else ')'}", sel))
    return out


def _label(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _spearman(x, y) -> float | None:
    if len(x) < 3 or len(set(x)) < 2 or len(set(y)) < 2:
        return None
    from scipy.stats import spearmanr

    rho = float(spearmanr(x, y).statistic)
    return rho if math.isfinite(rho) else None


def _median(values) -> float | None:
    v = sorted(x for x in values if x is not None)
    return percentile(v, 0.5) if v else None


def summarize_study(spec, rows: list[dict], spec_arg: str, out: str, wall_s: float | None = None) -> dict:
    """The summary of ``rows`` (any order) of ``spec``, as written to ``summary.json``.

    Parameters
    ----------
    spec : StudySpec
    rows : list of dict
    spec_arg : str
        The spec as the user named it (for the rerun commands).
    out : str
        The study's output directory (for the rerun commands).
    wall_s : float, optional
        Wall time of this invocation (s).
    """
    rows = sorted(rows, key=lambda r: r["run"])
    counts = Counter(r["status"] for r in rows)
    ok = [r for r in rows if r["status"] == "ok"]
    dist = {}
    for m in METRICS:
        v = sorted(r[m] for r in ok if r.get(m) is not None)
        dist[m] = {"n": len(v), **{q: (percentile(v, p) if v else None) for q, p in QUANTILES.items()}}
    walls = sorted(r["wall_time_s"] for r in rows if r.get("wall_time_s") is not None and r["status"] != "error")
    params = {}
    for name in spec.names:
        per = []
        for label, sel in groups(spec, name, rows):
            good = [r for r in sel if r["status"] == "ok"]
            per.append({"value": label, "runs": len(sel),
                        "diverged_fraction": (sum(r["status"] == "diverged" for r in sel) / len(sel)) if sel else None,
                        "median": {m: _median(r[m] for r in good) for m in METRICS}})
        xs = [r[name] for r in ok]
        rho = {m: _spearman([x for x, r in zip(xs, ok) if r[m] is not None], [r[m] for r in ok if r[m] is not None])
               for m in METRICS} if ok and _numeric(xs) else {}
        params[name] = {"by_value": per, "spearman": rho}

    def entry(r, what):
        return {"run": r["run"], "value": r.get(what) if what != "mse_worse" else worse_mse(r),
                **{n: r[n] for n in spec.names}, "status": r["status"], "cause": r.get("cause"),
                "command": rerun_command(spec_arg, out, r["run"])}

    diverged = sorted((r for r in rows if r["status"] == "diverged"), key=lambda r: (r["diverged_at_s"] or 0.0))
    worst = {
        "mse_worse": [entry(r, "mse_worse") for r in sorted(ok, key=lambda r: -(worse_mse(r) or 0.0))[:WORST]],
        "internal_force_error_rms_N": [entry(r, "internal_force_error_rms_N") for r in
                                       sorted(ok, key=lambda r: -(r["internal_force_error_rms_N"] or 0.0))[:WORST]],
        "diverged_earliest": [entry(r, "diverged_at_s") for r in diverged[:WORST]],
        "errors": [entry(r, "cause") for r in rows if r["status"] == "error"][:WORST],
    }
    return {
        "study": spec.name, "description": spec.description, "spec_file": str(spec_arg), "spec": spec.raw,
        "fingerprint": spec.fingerprint(), "duration_s": spec.duration,
        "runs": {"total": spec.n_runs, "done": len(rows), **{s: counts.get(s, 0) for s in STATUSES}},
        "metrics": dist,
        "wall_time_s": {"study": wall_s, "per_run_p50": percentile(walls, 0.5) if walls else None,
                        "per_run_max": walls[-1] if walls else None, "sum": float(sum(walls))},
        "parameters": params,
        "worst": worst,
    }


def _f(v, spec="{:.3g}") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return spec.format(v)
    return str(v)


#: Metric columns in the markdown tables, with their labels.
_LABELS = {"mse_x1": "MSE x1 (m^2)", "mse_x2": "MSE x2 (m^2)", "settling_time_s_x1": "settling x1 (s)",
           "settling_time_s_x2": "settling x2 (s)", "internal_force_error_rms_N": "F_I error RMS (N)",
           "internal_force_error_max_N": "F_I error max (N)", "chattering_Nm": "chattering (N*m)",
           "effort_rms_Nm": "effort RMS (N*m)"}
#: The metrics the per-parameter tables show (the rest are in summary.json).
_SHOWN = ("mse_x1", "internal_force_error_rms_N", "chattering_Nm")


def markdown(s: dict, figures: list[str] = ()) -> str:
    """``summary.md`` from :func:`summarize_study`'s mapping and the figure file names."""
    runs = s["runs"]
    lines = [f"# Study `{s['study']}`", ""]
    if s.get("description"):
        lines += [" ".join(s["description"].split()), ""]
    lines += [f"Spec `{s['spec_file']}`: scenario `{s['spec'].get('scenario')}`, {s['duration_s']:g} s per run, "
              f"seed {s['spec'].get('seed', 0)}; fingerprint `{s['fingerprint']}`.", "",
              "```yaml", *_yaml(s["spec"]), "```", "",
              f"Runs: {runs['done']} of {runs['total']} done: {runs['ok']} ok, {runs['diverged']} diverged, "
              f"{runs['error']} error.", ""]
    w = s["wall_time_s"]
    if w.get("per_run_p50") is not None:
        lines += [f"Wall time per run: median {w['per_run_p50']:.3f} s, max {w['per_run_max']:.3f} s; "
                  f"{w['sum']:.1f} s of worker time in all"
                  + (f", {w['study']:.1f} s for this invocation." if w.get("study") else "."), ""]
    lines += ["## Metrics (runs of status ok)", "", "| metric | n | " + " | ".join(QUANTILES) + " |",
              "|---|---|" + "---|" * len(QUANTILES)]
    for m, d in s["metrics"].items():
        lines.append(f"| {_LABELS[m]} | {d['n']} | " + " | ".join(_f(d[q]) for q in QUANTILES) + " |")
    lines += ["", "## By parameter", "",
              "Fraction of runs diverged and median metrics per value (or quintile of the drawn values); "
              "Spearman's rho of each metric against the parameter over the ok runs.", ""]
    for name, p in s["parameters"].items():
        lines += [f"### `{name}`", "", "| value | runs | diverged | " + " | ".join(f"median {_LABELS[m]}" for m in _SHOWN)
                  + " |", "|---|---|---|" + "---|" * len(_SHOWN)]
        for b in p["by_value"]:
            lines.append(f"| {b['value']} | {b['runs']} | {_f(b['diverged_fraction'], '{:.0%}')} | "
                         + " | ".join(_f(b["median"][m]) for m in _SHOWN) + " |")
        if p["spearman"]:
            lines += ["", "Spearman's rho: " + ", ".join(f"{_LABELS[m]} {_f(r, '{:+.2f}')}"
                                                         for m, r in p["spearman"].items()) + "."]
        lines.append("")
    titles = {"mse_worse": "Largest MSE (worse axis, m^2)", "internal_force_error_rms_N": "Largest F_I error RMS (N)",
              "diverged_earliest": "Diverged earliest (s)", "errors": "Errors"}
    lines += ["## Worst runs", ""]
    for key, entries in s["worst"].items():
        if not entries:
            continue
        lines += [f"### {titles[key]}", ""]
        for e in entries:
            vals = ", ".join(f"{n} = {_f(e[n])}" for n in s["parameters"])
            lines.append(f"- run {e['run']}: {_f(e['value'])} ({vals})" + (f"; {e['cause']}" if e.get("cause") and key != "errors" else ""))
            lines.append(f"  `{e['command']}`")
        lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    return "\n".join(lines).rstrip() + "\n"


def _yaml(data: dict) -> list[str]:
    import yaml

    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None).rstrip().splitlines()
