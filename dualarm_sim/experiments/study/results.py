"""What one run yields (its row), the journal of finished rows, and ``results.parquet``.

A row is a flat mapping: ``run``, ``seed`` (the noise seed ``sim.seed``), each varied
parameter under its dotted name, ``status`` (``ok``, ``diverged``, ``error``), then the
figures of merit of :func:`dualarm_sim.analysis.metrics.summarize_result` flattened per axis
(:data:`METRICS`), ``constraint_violation_max_m`` (the grasps' largest give, m: 0 on the
analytic engine's rigid grasps, MuJoCo's measured) and the run's ``wall_time_s``. A run
that diverges is a result (:func:`~dualarm_sim.simulation.simulator.run_scenario`); any other exception is status ``error`` with its
message in ``cause``, and the study goes on.

The journal (``journal.jsonl`` in the output directory) holds one JSON line per finished
run, appended and flushed to disk per batch: a crash or Ctrl-C leaves it readable (at
worst a torn last line, which :meth:`Journal.read` skips and :meth:`Journal.append`
cuts off first). ``results.parquet`` is written from it.

>>> from dualarm_sim.params.scenario import load_scenario
>>> row = run_one(load_scenario("paper"), 7, {"sim.duration": 0.05, "controller.K_I": 0.5})
>>> row["run"], row["status"], row["controller.K_I"], sorted(set(METRICS) - set(row))
(7, 'ok', 0.5, [])
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Iterable

from dualarm_sim.analysis.metrics import summarize_result
from dualarm_sim.params.scenario import Scenario

#: The figures of merit of a row, in column order.
METRICS = ("mse_x1", "mse_x2", "settling_time_s_x1", "settling_time_s_x2",
           "internal_force_error_rms_N", "internal_force_error_max_N", "chattering_Nm", "effort_rms_Nm")
#: The plant's figure of a row: the grasp constraints' largest violation over the run (m).
VIOLATION = "constraint_violation_max_m"
#: The statuses of a run.
STATUSES = ("ok", "diverged", "error")
#: The metric keys of summarize_result that are per axis, and their column prefixes.
_PER_AXIS = {"mse": "mse", "settling_time_s": "settling_time_s"}


def _finite(v):
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def _plain(v):
    """A parameter value as JSON holds it (a schema tuple as a list)."""
    return list(v) if isinstance(v, tuple) else v


def metric_columns(metrics: dict) -> dict:
    """The :data:`METRICS` columns of one :func:`summarize_result` mapping (None where absent)."""
    out = {}
    for key, prefix in _PER_AXIS.items():
        vals = metrics.get(key) or [None, None]
        out[f"{prefix}_x1"], out[f"{prefix}_x2"] = (_finite(v) for v in vals[:2])
    for key in METRICS:
        if key not in out:
            out[key] = _finite(metrics.get(key))
    return out


def run_one(base: Scenario, run: int, overrides: dict) -> dict:
    """Simulate run ``run``: ``base`` with ``overrides``; return its row, whatever happens.

    Parameters
    ----------
    base : Scenario
        The study's scenario (its ``duration`` and fixed overrides applied).
    run : int
        The run index (kept in the row).
    overrides : dict
        Dotted name -> value: the varied parameters and ``sim.seed``.

    Returns
    -------
    dict
        The row; ``status`` is ``error`` (with the exception in ``cause``) when the run
        could not be simulated.
    """
    from dualarm_sim.simulation.simulator import run_scenario

    row = {"run": int(run), "seed": overrides.get("sim.seed")}
    row.update({k: _plain(v) for k, v in overrides.items() if k != "sim.seed"})
    t0 = time.perf_counter()
    try:
        res = run_scenario(base.with_overrides(overrides))
        m = summarize_result(res)
        row.update(status="diverged" if m["diverged"] else "ok", diverged=bool(m["diverged"]),
                   diverged_at_s=_finite(m["diverged_at_s"]), cause=m["cause"])
        row.update(metric_columns(m))
        row[VIOLATION] = float(m.get(VIOLATION, 0.0))  # none on the analytic engine: rigid grasps
        row["wall_time_s"] = float(m["wall_time_s"])
    except Exception as err:  # noqa: BLE001  one bad run is a row, not the end of the study
        row.update(status="error", diverged=False, diverged_at_s=None,
                   cause=f"{type(err).__name__}: {' '.join(str(err).split())}")
        row.update(metric_columns({}))
        row[VIOLATION] = None
        row["wall_time_s"] = time.perf_counter() - t0
    return row


def error_rows(items: Iterable[tuple[int, dict]], cause: str) -> list[dict]:
    """Rows of status ``error`` for runs whose whole task failed (e.g. it killed its workers)."""
    rows = []
    for run, ov in items:
        row = {"run": int(run), "seed": ov.get("sim.seed")}
        row.update({k: _plain(v) for k, v in ov.items() if k != "sim.seed"})
        row.update(status="error", diverged=False, diverged_at_s=None, cause=cause)
        row.update(metric_columns({}))
        row[VIOLATION] = None
        row["wall_time_s"] = None
        rows.append(row)
    return rows


def simulated_seconds(row: dict, duration: float) -> float:
    """The simulated time a row stands for: the whole run, or up to its divergence (s)."""
    if row.get("status") == "error":
        return 0.0
    at = row.get("diverged_at_s")
    return float(at) if row.get("diverged") and at is not None else float(duration)


class Journal:
    """The append-only record of finished rows, ``DIR/journal.jsonl``.

    Parameters
    ----------
    path : Path
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def read(self) -> dict[int, dict]:
        """run -> row, the last record of each run winning; a torn line is skipped."""
        rows: dict[int, dict] = {}
        if not self.path.is_file():
            return rows
        with self.path.open("rb") as fh:
            for line in fh:
                try:
                    row = json.loads(line)
                except ValueError:
                    continue  # the torn last line of a crash
                if isinstance(row, dict) and isinstance(row.get("run"), int):
                    rows[row["run"]] = row
        return rows

    def _repair(self) -> None:
        """Cut a torn last line, so the next record starts on a line of its own."""
        if not self.path.is_file():
            return
        with self.path.open("rb+") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            if size == 0:
                return
            fh.seek(size - 1)
            if fh.read(1) == b"\n":
                return
            fh.seek(0)
            data = fh.read()
            fh.truncate(data.rfind(b"\n") + 1)

    def append(self, rows: Iterable[dict]) -> None:
        """Append rows and flush them to disk (one batch: one write, one fsync)."""
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in rows)
        if not text:
            return
        self._repair()
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def write_parquet(rows: Iterable[dict], names: list[str], path: str | Path) -> Path:
    """Write rows sorted by run to a Parquet file with the study's columns.

    Parameters
    ----------
    rows : iterable of dict
    names : list of str
        The varied parameters' dotted names (their columns, after ``run`` and ``seed``).
    path : Path

    Returns
    -------
    Path
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(rows, key=lambda r: r["run"])
    f64, i64, text = pa.float64(), pa.int64(), pa.string()
    fixed = {"run": i64, "seed": i64, "status": text, "diverged": pa.bool_(), "diverged_at_s": f64,
             "cause": text, **{m: f64 for m in METRICS}, VIOLATION: f64, "wall_time_s": f64}
    order = ["run", "seed", *names, "status", "diverged", "diverged_at_s", "cause", *METRICS, VIOLATION,
             "wall_time_s"]
    cols = {}
    for c in order:
        values = [r.get(c) for r in rows]
        cols[c] = pa.array(values, type=fixed[c]) if c in fixed else pa.array(values)
    path = Path(path)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)  # never a half-written results.parquet
    return path
