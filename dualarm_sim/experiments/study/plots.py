"""A study's figures: each metric against each varied parameter, and maps.

- ``param_<name>.png``, one per varied parameter: a panel per metric (the ``ok`` runs,
  scattered against a number or strip-plotted per value, log scale where a metric spans
  decades) and a last panel with the fraction of runs diverged per value or quintile.
- ``map_<a>__<b>.png``, per pair of varied parameters: cells of the two (their grid or
  choice values, or six bins of a drawn number), coloured by the fraction of runs diverged,
  the median worse-axis MSE and the median internal-force error RMS; each cell gives its
  run count. A log-uniform parameter has a log axis and log-spaced bins. Other grid parameters with at most four combinations split the map into
  rows, so a map never mixes, say, two internal-force laws.

Which pairs: ``maps`` in the spec when it lists them; else every pair of up to four varied
parameters; else the pairs of the four that change the divergence rate or a metric most.
A parameter's axis says its units, from the schema. Drawn in the one matplotlib set-up,
:mod:`dualarm_sim.drawing.plotting`.
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np

from dualarm_sim.params.scenario import schema_rows
from dualarm_sim.drawing.plotting import figure, save, styled
from dualarm_sim.experiments.study.results import METRICS
from dualarm_sim.experiments.study.summary import _LABELS, _label, groups, worse_mse

#: Cells along a drawn numeric parameter of a map.
MAP_BINS = 6
#: Rows (combinations of the other grid parameters) a map splits into at most.
MAX_FACETS = 4


def axis_label(name: str) -> str:
    """A varied parameter's name with its units from the schema: ``controller.K_I (dimensionless)``,
    ``object.mass (kg)``, ``arm2.link_masses (kg)``; a choice without units alone."""
    units = {n.replace("arms[i].", "arm."): spec.units for n, _, spec in schema_rows()}
    units = units.get(re.sub(r"^arm\d+\.", "arm.", name), "")
    return f"{name} ({'dimensionless' if units == '1' else units})" if units else name


def _ticks(ax, axis: str, labels: list[str], fontsize: float = 7) -> None:
    """Category tick labels, turned upright when more than four would crowd each other."""
    getattr(ax, f"set_{axis}ticks")(range(len(labels)), labels, fontsize=fontsize,
                                    rotation=90 if axis == "x" and len(labels) > 4 else 0)


def _file_part(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _categorical(spec, name, rows) -> bool:
    kind = next(d.kind for d in spec.vary if d.name == name)
    return kind in ("grid", "choice") or not all(_is_number(r[name]) for r in rows)


def _logarithmic(spec, name) -> bool:
    return next(d.kind for d in spec.vary if d.name == name) == "loguniform"


@styled
def parameter_figure(spec, name: str, rows: list[dict], path: Path) -> Path:
    """``param_<name>.png``: every metric against parameter ``name``."""
    ok = [r for r in rows if r["status"] == "ok"]
    cat = _categorical(spec, name, rows)
    fig = figure((13, 10), dpi=100)
    axes = fig.subplots(3, 3)
    labels = [g[0] for g in groups(spec, name, rows)]
    where = {lab: i for i, lab in enumerate(labels)}
    rng = np.random.default_rng(0)  # jitter only
    for ax, m in zip(axes.flat, METRICS):
        sel = [r for r in ok if r[m] is not None]
        y = np.array([r[m] for r in sel], dtype=float)
        if cat:
            x = np.array([where.get(_label(r[name]), 0) for r in sel], dtype=float)
            x = x + rng.uniform(-0.2, 0.2, x.size)
            _ticks(ax, "x", labels, fontsize=8)
        else:
            x = np.array([r[name] for r in sel], dtype=float)
        ax.scatter(x, y, s=6, alpha=0.5, lw=0)
        if not cat and _logarithmic(spec, name):
            ax.set_xscale("log")
        if y.size and np.all(y > 0) and y.max() / max(y.min(), 1e-300) > 100:
            ax.set_yscale("log")
        ax.set_title(_LABELS[m])
    ax = axes.flat[-1]
    grouped = groups(spec, name, rows)
    frac = [sum(r["status"] == "diverged" for r in sel) / len(sel) if sel else 0.0 for _, sel in grouped]
    ax.bar(range(len(grouped)), frac, color="tab:red")
    _ticks(ax, "x", [g[0] for g in grouped])
    ax.set_ylim(0, 1)
    ax.set_title("fraction of runs diverged")
    fig.suptitle(f"study {spec.name}: metrics against {name} ({len(ok)} ok runs of {len(rows)}; "
                 f"scenario {spec.scenario}, {spec.duration:g} s per run)")
    fig.supxlabel(axis_label(name))
    fig.tight_layout()
    return save(fig, path, dpi=100)


def _axis(spec, name: str, rows: list[dict]):
    """Tick labels of parameter ``name`` on a map, and a function giving a row's cell index
    (over all the study's rows, so every facet has the same cells)."""
    if _categorical(spec, name, rows):
        by = {}
        for r in rows:
            by.setdefault(_label(r[name]), r[name])
        labels = sorted(by, key=lambda k: (0, by[k], "") if _is_number(by[k]) else (1, 0, k))
        return labels, lambda r: labels.index(_label(r[name]))
    x = np.array([r[name] for r in rows], dtype=float)
    if _logarithmic(spec, name):
        edges = np.geomspace(x.min(), x.max(), MAP_BINS + 1)
        labels = [f"{math.sqrt(a * b):.2g}" for a, b in zip(edges[:-1], edges[1:])]
    else:
        edges = np.linspace(x.min(), x.max(), MAP_BINS + 1)
        labels = [f"{(a + b) / 2:.3g}" for a, b in zip(edges[:-1], edges[1:])]
    return labels, lambda r: int(np.clip(np.searchsorted(edges, r[name], side="right") - 1, 0, MAP_BINS - 1))


def _facets(spec, a: str, b: str, rows: list[dict]) -> list[tuple[str, list[dict]]]:
    others = [d for d in spec.grid if d.name not in (a, b)]
    if not others or math.prod(len(d.args) for d in others) > MAX_FACETS:
        return [("all runs", rows)]
    out = []
    for combo in itertools.product(*(d.args for d in others)):
        sel = [r for r in rows if all(r[d.name] == v for d, v in zip(others, combo))]
        out.append((", ".join(f"{d.name} = {v}" for d, v in zip(others, combo)), sel))
    return out


@styled
def map_figure(spec, a: str, b: str, rows: list[dict], path: Path) -> Path:
    """``map_<a>__<b>.png``: fraction diverged and median metrics per cell of (a, b)."""
    facets = _facets(spec, a, b, rows)
    xl, ix = _axis(spec, a, rows)
    yl, iy = _axis(spec, b, rows)
    panels = (("fraction diverged", None, "fraction of the cell's runs"),
              ("median worse-axis MSE (m^2), log10", "mse", "log10(MSE / m^2)"),
              ("median F_I error RMS (N), log10", "internal_force_error_rms_N", "log10(RMS / N)"))
    fig = figure((15, 0.6 + 3.8 * len(facets)), dpi=100)
    axes = fig.subplots(len(facets), 3, squeeze=False)
    for fi, (title, sel) in enumerate(facets):
        cell = {}
        for r in sel:
            cell.setdefault((iy(r), ix(r)), []).append(r)
        for pi, (label, metric, bar_label) in enumerate(panels):
            grid = np.full((len(yl), len(xl)), np.nan)
            for (j, i), rs in cell.items():
                if metric is None:
                    grid[j, i] = sum(r["status"] == "diverged" for r in rs) / len(rs)
                else:
                    v = [worse_mse(r) if metric == "mse" else r[metric] for r in rs if r["status"] == "ok"]
                    v = [x for x in v if x is not None and x > 0]
                    grid[j, i] = math.log10(float(np.median(v))) if v else np.nan
            ax = axes[fi, pi]
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap="Reds" if metric is None else "viridis",
                           vmin=0 if metric is None else None, vmax=1 if metric is None else None)
            fig.colorbar(im, ax=ax, fraction=0.046).set_label(bar_label, fontsize=7)
            counts = {len(rs) for rs in cell.values()}
            for (j, i), rs in cell.items():
                v = grid[j, i]
                if metric is None:   # dark red from 0.6 on: white text there
                    txt, colour = f"{v:.2f}" + ("" if len(counts) == 1 else f"\n(n={len(rs)})"), \
                        "white" if v > 0.6 else "black"
                else:                # a blank cell (no ok run): a grey dash
                    txt, colour = ("-", "0.4") if math.isnan(v) else (f"{v:.1f}", "white")
                ax.text(i, j, txt, ha="center", va="center", fontsize=7, color=colour)
            if metric is None and len(counts) == 1:
                label = f"{label} (n = {counts.pop()} per cell)"
            _ticks(ax, "x", xl)
            _ticks(ax, "y", yl)
            ax.grid(False)
            ax.set_xlabel(axis_label(a))
            ax.set_ylabel(axis_label(b))
            ax.set_title(f"{label}" + (f"\n{title}" if len(facets) > 1 else ""))
    fig.suptitle(f"study {spec.name}: {b} against {a} ({len(rows)} runs; scenario {spec.scenario}, "
                 f"{spec.duration:g} s per run; blank, -: no ok run in the cell)")
    fig.tight_layout()
    return save(fig, path, dpi=100)


def map_pairs(spec, summary: dict) -> list[tuple[str, str]]:
    """The pairs of parameters to map (see the module's docstring)."""
    if spec.raw.get("maps"):
        return [tuple(p) for p in spec.raw["maps"]]
    names = spec.names
    if len(names) > 4:
        def influence(n):
            p = summary["parameters"][n]
            fr = [b["diverged_fraction"] or 0.0 for b in p["by_value"]]
            rho = [abs(r) for r in p["spearman"].values() if r is not None]
            return (max(fr) - min(fr) if fr else 0.0) + (max(rho) if rho else 0.0)
        names = sorted(names, key=influence, reverse=True)[:4]
    return list(itertools.combinations(names, 2))


def write_figures(spec, rows: list[dict], summary: dict, out: Path) -> list[str]:
    """Every figure of the study into ``out``; their file names, relative to ``out``."""
    for old in list(out.glob("param_*.png")) + list(out.glob("map_*.png")):
        old.unlink()  # a figure of an earlier pairing would outlive its summary
    if not rows:
        return []
    files = [parameter_figure(spec, n, rows, out / f"param_{_file_part(n)}.png") for n in spec.names]
    for a, b in map_pairs(spec, summary):
        files.append(map_figure(spec, a, b, rows, out / f"map_{_file_part(a)}__{_file_part(b)}.png"))
    return [f.name for f in files]
