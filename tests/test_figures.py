"""The paper's figures say what they show (dualarm_sim.drawing.figures), and reproduce writes them.

The figures are inspected as matplotlib objects (Agg backend): axis labels, the artists
of the references and of the metric window, the scales, the y-limits and the caption.
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from dualarm_sim.drawing import figures  # noqa: E402
from dualarm_sim.params.scenario import load_scenario  # noqa: E402
from dualarm_sim.analysis.run_arrays import RunArrays  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
F_ID = np.array([5.0, 5.0, -5.0, -5.0])


def run_arrays(spike_at: int | None = None, spike: float = 100.0, with_F_Id: bool = True) -> RunArrays:
    """A 3 s run at 1 kHz: a decaying tracking error, a small e_FI ripple, one optional spike."""
    t = np.arange(0.0, 3.0, 0.001)
    x_d = np.stack([0.8 + 0.3 * np.cos(t)] * 2, axis=1)
    e = -0.1 * np.exp(-8.0 * t)[:, None] * np.ones((1, 2))
    e_FI = 0.01 * np.sin(np.outer(t, [1.0, 2.0, 3.0, 4.0]))
    if spike_at is not None:
        e_FI[spike_at, 0] = spike
    return RunArrays(ticks=np.arange(t.size), t=t, e=e, e_FI=e_FI, tau=np.zeros((t.size, 2, 2)), x=x_d + e,
                     x_d=x_d, F_Id=np.tile(F_ID, (t.size, 1)) if with_F_Id else None)


@pytest.fixture
def info():
    return figures.figure_info(load_scenario("paper"), "offline simulation", source="paper")


def caption_of(fig) -> str:
    return fig.texts[-1].get_text()


def window_spans(ax):
    return [p for p in ax.patches if p.get_label().startswith("metric window")]


def main_axes(fig):
    """The main plots of a figure of main plots with a zoom beside each (left column)."""
    return [ax for ax in fig.axes if ax.get_subplotspec().colspan.start == 0
            and ax.get_subplotspec().colspan.stop == 1]


def test_internal_force_axes_name_arm_and_component(info):
    fig = figures.internal_force_figure({"proposed": run_arrays()}, 1, info)
    labels = [ax.get_ylabel() for ax in main_axes(fig)]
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


def test_linear_plots_a_zoom_of_the_window_beside_and_a_log_plot_of_the_error_norm(info):
    runs = {"proposed": run_arrays(), "baseline": run_arrays()}
    for fig in (figures.tracking_figure(runs, info), figures.internal_force_figure(runs, 0, info)):
        assert all(ax.get_yscale() == "linear" for ax in fig.axes)
        assert not any(ax.child_axes for ax in fig.axes)      # no inset over the data
    fig = figures.error_figure(runs, info)
    main = main_axes(fig)
    zoom = [ax for ax in fig.axes if ax.get_subplotspec().colspan.start == 1]
    (log_ax,) = [ax for ax in fig.axes if ax.get_subplotspec().colspan.stop - ax.get_subplotspec().colspan.start == 2]
    assert [ax.get_yscale() for ax in main + zoom] == ["linear"] * 4 and log_ax.get_yscale() == "log"
    assert [ax.get_ylabel() for ax in main] == ["object, x: e (m)", "object, y: e (m)"]
    assert min(zoom[0].get_lines()[0].get_xdata()) >= figures.METRIC_T0 - 1e-9
    band = [p for p in main[0].patches if p.get_label().startswith("settling band")]
    assert len(band) == 1 and window_spans(main[0])
    # |e| on the log axis: the 0.1 m transient and the 1e-6 m tail both inside the limits
    norm = log_ax.get_lines()[0].get_ydata()
    np.testing.assert_allclose(norm[0], 0.1 * np.sqrt(2))
    lo, hi = log_ax.get_ylim()
    assert lo < 0.1 * np.sqrt(2) * np.exp(-8.0 * 2.9) and hi > 0.1


def test_the_zoom_of_a_small_error_is_in_micrometres_without_an_offset(info):
    r = run_arrays()
    e = np.broadcast_to(2e-5 + 1e-6 * np.sin(10.0 * r.t)[:, None], r.e.shape).copy()      # 20 µm +- 1 µm
    r = replace(r, e=e, x=r.x_d + e)
    fig = figures.error_figure({"proposed": r}, info)
    zoom = fig.axes[1]
    assert zoom.get_ylabel() == "e (µm)"
    lo, hi = zoom.get_ylim()
    assert 18.0 < lo < 19.5 and 20.5 < hi < 22.0
    fig.canvas.draw()
    assert zoom.yaxis.get_offset_text().get_text() == ""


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
    return subprocess.run([sys.executable, "-m", "dualarm_sim.experiments.reproduce", *args], cwd=cwd, text=True,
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
    from dualarm_sim.experiments.reproduce import build_parser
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


def test_a_run_shorter_than_the_window_says_its_zoom_is_empty(info):
    r = run_arrays()
    short = RunArrays(**{f.name: None if getattr(r, f.name) is None else getattr(r, f.name)[:500]
                         for f in fields(r)})     # 0.5 s: no sample at t > 1 s
    for fig in (figures.error_figure({"short": short}, info), figures.internal_force_figure({"short": short}, 0, info)):
        assert fig.axes[1].get_title() == "zoom: no sample at t > 1 s"
    assert figures.error_figure({"proposed": run_arrays()}, info).axes[1].get_title() == \
        "zoom: all within the settling band"
