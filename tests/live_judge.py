"""Judging a wall-clock run on the whole of it: the criteria a collapse cannot pass.

A run passes when the plant's own whole-run counts show no safe hold and no period that
ran on an old command (a loop message that did not arrive in time), every tick from 0 to
the end was commanded, the tracking error at every one of the paper's instants within the
run is nominal, the internal-force error never passed 1 N after the first second, and,
for the composed graph (run_all's default), the run equals the offline simulation tick
for tick: its nodes hand states and commands over in-process, so a run that lost nothing
is the lockstep run on the wall clock.

Nothing here depends on how fast the machine is: a slow or loaded machine makes the run
late, not different.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from dualarm_sim.analysis.metrics import PAPER_INSTANTS

#: |e|^2 at each paper instant (m^2, per axis): the paper's claim is 5.8e-8 / 5e-9, ours 2.4e-10.
MSE_MAX = 1e-8
#: The internal-force error after the first second (N): nominal is 0.04 N.
FORCE_MAX_N = 1.0
#: The composed graph against the offline simulation (m).
OFFLINE_TOL_M = 1e-9


@lru_cache(maxsize=4)
def offline_e(scenario: str = "paper") -> np.ndarray:
    from dualarm_sim.params.scenario import load_scenario
    from dualarm_sim.simulation.simulator import simulate

    return np.asarray(simulate(load_scenario(scenario)).e)


def load(out: Path) -> tuple[dict, dict]:
    s = json.loads((Path(out) / "summary.json").read_text())
    with np.load(Path(out) / "run.npz") as f:
        arrays = {k: f[k] for k in f.files}
    return s, arrays


def problems(out: Path, composed: bool = True, scenario: str = "paper", holds_allowed: int = 0) -> list[str]:
    """What is wrong with the run whose outputs are in ``out`` (empty: nothing)."""
    s, a = load(out)
    bad = []
    if "safe_holds" not in s:
        bad.append("no whole-run counts from the plant (its timing file is missing)")
    elif s["safe_holds"] > holds_allowed:
        bad.append(f"{s['safe_holds']} safe holds at t = {s.get('safe_hold_starts_s')} s")
    if s.get("late_command_ticks", 0):
        bad.append(f"{s['late_command_ticks']} periods ran on an older command")
    ticks, t, e = a["ticks"], a["t"], a["e"]
    if not ticks.size:
        return bad + ["no tick was collected"]
    if not np.array_equal(ticks, np.arange(ticks[0], ticks[0] + ticks.size)) or ticks[0] != 0:
        missing = int(ticks[-1] - ticks[0] + 1 - ticks.size)
        bad.append(f"ticks not contiguous from 0: first {ticks[0]}, {missing} missing of {ticks[-1] + 1}")
    for w in PAPER_INSTANTS:
        if w <= t[-1] + 1e-9:
            i = int(np.argmin(np.abs(t - w)))
            sq = e[i] ** 2
            if np.max(sq) > MSE_MAX:
                bad.append(f"|e|^2 at t = {w:g} s is {sq.tolist()} m^2 (> {MSE_MAX:g})")
    fmax = s.get("internal_force_error_max_N")
    if fmax is None or not fmax <= FORCE_MAX_N:
        bad.append(f"internal-force error max {fmax} N (> {FORCE_MAX_N:g} N)")
    if composed:
        ref = offline_e(scenario)
        n = min(int(ticks[-1]) + 1, ref.shape[0])
        keep = ticks < n
        dev = float(np.max(np.abs(e[keep] - ref[ticks[keep]]))) if keep.any() else float("nan")
        if not dev <= OFFLINE_TOL_M:
            first = ticks[keep][np.argmax(np.max(np.abs(e[keep] - ref[ticks[keep]]), axis=1) > OFFLINE_TOL_M)]
            bad.append(f"differs from the offline simulation by {dev:.3g} m (from t = {first * 1e-3:.3f} s)")
    return bad


def describe(out: Path) -> str:
    """One line of the run's figures, for the test log and the closing note."""
    s, a = load(out)
    cpu = s.get("cpu_percent", {})
    return (f"ticks {s.get('ticks')}, holds {s.get('safe_holds')}, late {s.get('late_command_ticks')}, "
            f"MSE {s.get('mse')}, e_FI max {s.get('internal_force_error_max_N')} N, "
            f"verdict {s.get('verdict')}, CPU {cpu}, limit {s.get('cpu_limit')}")
