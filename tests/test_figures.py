"""The paper's figures say what they show (dualarm_sim.figures), and reproduce writes them.

The figures are inspected as matplotlib objects (Agg backend): axis labels, the artists
of the references and of the metric window, the scales, the y-limits and the caption.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from dualarm_sim import figures  # noqa: E402
from dualarm_sim.params import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
F_ID = np.array([5.0, 5.0, -5.0, -5.0])


def run_arrays(spike_at: int | None = None, spike: float = 100.0, with_F_Id: bool = True) -> dict:
    """A 3 s run at 1 kHz: a decaying tracking error, a small e_FI ripple, one optional spike."""
    t = np.arange(0.0, 3.0, 0.001)
    x_d = np.stack([0.8 + 0.3 * np.cos(t)] * 2, axis=1)
    e = -0.1 * np.exp(-8.0 * t)[:, None] * np.ones((1, 2))
    e_FI = 0.01 * np.sin(np.outer(t, [1.0, 2.0, 3.0, 4.0]))
    if spike_at is not None:
        e_FI[spike_at, 0] = spike
    out = {"t": t, "x": x_d + e, "x_d": x_d, "e_FI": e_FI}
    if with_F_Id:
        out["F_Id"] = np.tile(F_ID, (t.size, 1))
    return out


@pytest.fixture
def info():
    return figures.figure_info(load_scenario("paper"), "offline simulation", source="paper")


def caption_of(fig) -> str:
    return fig.texts[-1].get_text()


def window_spans(ax):
    return [p for p in ax.patches if p.get_label().startswith("metric window")]


def test_internal_force_axes_name_arm_and_component(info):
    fig = figures.internal_force_figure({"proposed": run_arrays()}, 1, info)
    labels = [ax.get_ylabel() for ax in fig.axes[:2]]
    assert labels == ["arm 2, x: F_I (N)", "arm 2, y: F_I (N)"]
    assert not any("e_FI" in label and label[-1].isdigit() for label in labels)


def test_internal_force_figure_draws_F_Id_and_the_metric_window(info):
    fig = figures.internal_force_figure({"proposed": run_arrays()}, 0, info)
    ax = fig.axes[0]
    ref = [line for line in ax.get_lines() if line.get_gid() == "F_Id"]
    assert len(ref) == 1 and ref[0].get_label() == "F_Id (desired)"
    np.testing.assert_allclose(ref[0].get_ydata(), 5.0)
    (span,) = window_spans(ax)
    x0 = span.get_x() if hasattr(span, "get_x") else span.get_xy()[0][0]   # Rectangle / Polygon
    assert x0 == pytest.approx(figures.METRIC_T0)


def test_F_Id_from_the_caption_info_when_the_run_does_not_carry_it(info):
    fig = figures.internal_force_figure({"recorded": run_arrays(with_F_Id=False)}, 1, info)
    ref = [line for line in fig.axes[0].get_lines() if line.get_gid() == "F_Id"]
    np.testing.assert_allclose(ref[0].get_ydata(), -5.0)
    # without any F_Id the figure says it shows the error
    fig = figures.internal_force_figure({"recorded": run_arrays(with_F_Id=False)}, 1, None)
    assert fig.axes[0].get_ylabel() == "arm 2, x: e_FI (N)"


def test_no_symlog_and_a_linear_inset_of_the_window(info):
    runs = {"proposed": run_arrays(), "baseline": run_arrays()}
    for fig in (figures.tracking_figure(runs, info), figures.error_figure(runs, info),
                figures.internal_force_figure(runs, 0, info)):
        assert all(ax.get_yscale() == "linear" for ax in fig.axes)
    fig = figures.error_figure(runs, info)
    main = fig.axes[0]
    insets = main.child_axes
    assert len(insets) == 1
    assert min(insets[0].get_lines()[0].get_xdata()) >= figures.METRIC_T0 - 1e-9
    band = [p for p in main.patches if p.get_label().startswith("settling band")]
    assert len(band) == 1 and window_spans(main)
    assert main.get_ylabel() == "object, x error (m)"
    assert fig.axes[1].get_ylabel() == "object, y error (m)"


def test_a_planted_one_sample_spike_does_not_set_the_y_range_and_is_named(info):
    clean = figures.internal_force_figure({"proposed": run_arrays()}, 0, info)
    assert "clipped" not in caption_of(clean)
    fig = figures.internal_force_figure({"proposed": run_arrays(spike_at=1500)}, 0, info)
    lo, hi = fig.axes[0].get_ylim()
    assert hi < 6.0 and lo > 4.0           # F_I = 5 N +- 0.01 N; the spike is at 105 N
    assert "y-range clipped: arm 1, x: 1 sample above" in caption_of(fig)
    on_axes = [t.get_text() for t in fig.axes[0].texts]
    assert "y-range clipped: 1 sample above" in on_axes


def test_a_transient_is_kept_in_the_range(info):
    """The initial tracking error (0.1 m, decaying over 0.5 s) is no spike."""
    fig = figures.error_figure({"proposed": run_arrays()}, info)
    lo, _ = fig.axes[0].get_ylim()
    assert lo < -0.1
    assert "clipped" not in caption_of(fig)


def test_caption_states_scenario_gains_and_clock(info):
    fig = figures.tracking_figure({"proposed": run_arrays()}, info)
    text = caption_of(fig)
    for part in ("scenario paper", "Λ = 10", "k_d = 50", "w = 2", "K_I = 5", "Γ = 0.01",
                 "clock: offline simulation, dt 1 ms", "metric window t > 1 s"):
        assert part in text, part
    assert fig.axes[0].get_ylabel() == "object, x (m)"


def test_robust_limits_keep_a_chattering_signal():
    y = np.where(np.arange(2000) % 2, 1.0, -1.0)      # switches every sample
    lo, hi, below, above = figures.robust_limits([y])
    assert lo < -1.0 and hi > 1.0 and below == above == 0


def reproduce(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "dualarm_sim.reproduce", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=600)


def test_reproduce_writes_the_figures_and_says_where(tmp_path):
    out = tmp_path / "repro"
    r = reproduce("--duration", "1.5", "--jobs", "1", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.rstrip().splitlines()[-1] == f"reproduce: outputs in {out.resolve()}"
    names = sorted(p.name for p in out.glob("fig*.png"))
    assert names == ["fig3_position_tracking.png", "fig4_tracking_error.png",
                     "fig5_internal_force_error_arm1.png", "fig6_internal_force_error_arm2.png"]
    assert (out / "summary.json").is_file()


def test_reproduce_default_output_and_deprecated_out(tmp_path):
    from dualarm_sim.reproduce import build_parser
    ap = build_parser()
    args = ap.parse_args([])
    assert args.output is None and args.output_what == "reproduce"   # a new out/reproduce/<date>_<time>
    assert ap.parse_args(["--out", "x"]).output == Path("x")
    assert re.search(r"--out\b(?!put)", ap.format_help()) is None


def test_reproduce_help_lists_scenarios_defaults_and_examples():
    r = reproduce("--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    assert "(default: a new directory out/reproduce/<date>_<time>" in text and "(default: 30.0)" in text
    assert "paper, robust, three_arms" in text
    tail = r.stdout.rstrip().splitlines()
    examples = tail[tail.index("Examples:") + 1:]
    assert 2 <= len(examples) <= 3 and all(e.startswith("  dualarm-reproduce") for e in examples)


def test_reproduce_bad_input_is_one_line(tmp_path):
    r = reproduce("--duration", "0", "-o", str(tmp_path))
    assert r.returncode == 2
    assert "sim.duration = 0.0 is out of range: allowed (0, 3600] s" in r.stderr
    r = reproduce("--scenario", "nope", "-o", str(tmp_path))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "nope" in r.stderr
