"""The naive baseline runs and reports every figure the bench compares (no speed targets:
those are measurements, not tests)."""

import json
import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.wall
def test_naive_baseline_reports_plausible_figures(ros_env, tmp_path):
    out = tmp_path / "baseline.json"
    run = subprocess.run([sys.executable, "-m", "dualarm_ros.perf.naive_baseline", "--duration", "2", "--json", str(out)],
                         env=ros_env, capture_output=True, text=True, timeout=45)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "period error" in run.stdout
    r = json.loads(out.read_text())
    assert set(r) >= {"tick_ratio", "period_error_ms", "latency_ms", "lost_messages", "cpu_percent"}
    assert set(r["period_error_ms"]) == {"p50", "p99", "p999", "max"}
    assert set(r["latency_ms"]) == {"p50", "p99", "max"}
    assert set(r["cpu_percent"]) == {"plant", "controller"}
    # the loop closed: ticks happened, commands came back, figures are finite and ordered
    assert 0 < r["tick_ratio"] <= 1.01  # a loaded machine may run few of them: figures, not a verdict
    assert r["details"]["per_topic"]["/joint_commands"]["received"] > 100
    lat = r["latency_ms"]
    assert all(math.isfinite(v) for v in lat.values()) and 0 < lat["p50"] <= lat["p99"] <= lat["max"] < 1000
    pe = r["period_error_ms"]
    assert 0 <= pe["p50"] <= pe["p99"] <= pe["p999"] <= pe["max"]
    assert isinstance(r["lost_messages"], int) and r["lost_messages"] >= 0
    assert all(0 < v < 250 for v in r["cpu_percent"].values())


@pytest.mark.wall
def test_run_baseline_returns_the_same_figures(ros_env):
    from dualarm_ros.perf.naive_baseline import run_baseline

    r = run_baseline(1.0, env=ros_env)
    assert r["details"]["controller_ticks"] > 0 and math.isfinite(r["latency_ms"]["p99"])
