"""Why a cell of the bench's table (:func:`dualarm_ros.perf.bench.print_table`) holds no figure.

A run of the graph too short for a figure (the MSE needs the paper's instant t = 1 s inside
it, the internal-force error a tick from t = 1 s on) has it as None in run_all's summary;
the table prints ``n/a`` there and, below it, one line per such figure with the reason
(:func:`dualarm_sim.analysis.metrics.why_absent`, the one home of those reasons). A ratio
against the baseline whose either side is absent or zero is printed as absent, never NaN.

>>> absent_lines({"duration_s": 1.0, "variants": {"compose+rt": {"mse": [None, None]}}})[0]
'  n/a of compose+rt: mse absent: no paper instant (t = 1, 4, ..., 28 s) in a 1 s run'
>>> ratio_text("period_p99", float("nan"))
'absent: period_p99 of the graph or of the baseline is absent or 0'
"""

from __future__ import annotations

import math

from dualarm_sim.analysis.metrics import why_absent

#: The figures of a graph's run (keys of run_all's summary) that a short run may lack.
SHORT_RUN_KEYS = ("mse", "internal_force_error_rms_N", "internal_force_error_in_time_rms_N",
                  "internal_force_error_late_rms_N")


def _missing(v) -> bool:
    vals = v if isinstance(v, (list, tuple)) else [v]
    return any(x is None or (isinstance(x, float) and math.isnan(x)) for x in vals)


def absent_lines(res: dict) -> list[str]:
    """One line per graph variant and figure of :data:`SHORT_RUN_KEYS` that is absent: why."""
    out = []
    for name, fig in res.get("variants", {}).items():
        for key in SHORT_RUN_KEYS:
            if key in fig and _missing(fig[key]):
                out.append(f"  n/a of {name}: {key} {why_absent(key, float(res['duration_s']))}")
    if res.get("variants"):
        out.append("  n/a elsewhere: not measured by that column (the baseline and the plain loop run no recorder, "
                   "reference or controller state; machine stalls need --witness)")
    return out


def ratio_text(name: str, value: float) -> str:
    """A ratio against the naive baseline as printed: two decimals, or absent with why."""
    if value is None or not math.isfinite(value):
        return f"absent: {name} of the graph or of the baseline is absent or 0"
    return f"{value:.2f}"
