"""The figures leave nothing over the data or over another label (tests/figure_check.py).

figure_check first has to find what a reader would see: an inset over a trace, a legend
over the caption, an inset's offset label under its title, a caption past the canvas. Then
every figure the product draws is rendered and measured the same way.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from dualarm_sim.drawing import figures  # noqa: E402
from dualarm_sim.drawing import plotting  # noqa: E402
from dualarm_sim.params.scenario import load_scenario  # noqa: E402
from dualarm_sim.reference.trajectory import Reference  # noqa: E402
from dualarm_sim.analysis.run_arrays import RunArrays  # noqa: E402
from figure_check import check_every_savefig, clashes  # noqa: E402

from test_figures import run_arrays  # noqa: E402


def traced():
    """A figure with one trace across the whole axes, as Fig. 5's F_I from t = 0 to 30 s."""
    fig = plotting.figure((7.5, 4.0))
    ax = fig.add_subplot()
    t = np.linspace(0.0, 30.0, 3000)
    ax.plot(t, 5.0 + 0.005 * np.sin(t), label="F_I")
    return fig, ax


def test_an_inset_over_a_trace_is_found():
    fig, ax = traced()
    ax.inset_axes([0.56, 0.5, 0.42, 0.4]).plot([1, 2], [1, 2])   # the old Fig. 5 zoom
    assert any(p.startswith("inset") and "covers the data" in p for p in clashes(fig))


def test_an_inset_beside_the_trace_is_not():
    fig, ax = traced()
    ax.set_ylim(4.99, 5.03)   # the trace in the lower part, the inset in the free upper part
    ax.inset_axes([0.56, 0.72, 0.42, 0.22]).plot([1, 2], [1, 2])
    assert clashes(fig) == []


def test_an_inset_offset_label_over_the_data_is_found():
    """The old Fig. 4: a 0.1 m transient, and an inset of the 2e-5 m tail whose "1e-5"
    exponent label sits above the inset, where the title is: matplotlib lifts the title over
    it, onto the main plot's trace."""
    fig = plotting.figure((7.5, 4.0))
    ax = fig.add_subplot()
    t = np.linspace(0.0, 3.0, 3000)
    e = np.where(t < 1.0, -0.1 * np.exp(-8.0 * t), 2e-5 + 1e-6 * np.sin(10.0 * t))
    ax.plot(t, e)
    ax.set_ylim(-0.105, 0.003)
    with plotting.matplotlib.rc_context({"axes.formatter.useoffset": True}):
        sub = ax.inset_axes([0.56, 0.5, 0.42, 0.4])
        sub.tick_params(labelsize=6)
        sub.plot(t[t > 1.0], e[t > 1.0])
        sub.set_title("zoom: t > 1 s, all within the settling band", fontsize=7, pad=2)
        problems = clashes(fig)
    assert sub.yaxis.get_offset_text().get_text() == "1e−5"
    assert "text 'zoom: t > 1 s, all within the settling band' covers the data of 'an axes'" in problems


def test_a_legend_over_the_caption_and_a_caption_past_the_canvas_are_found():
    fig, ax = traced()
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.0))
    fig.text(0.01, 0.005, "scenario three_arms; " * 12, fontsize=7)   # the old three_arms footer
    problems = clashes(fig)
    assert any("legend ['F_I']" in p and "overlaps" in p and "'scenario three_arms" in p for p in problems), problems
    assert any(p.startswith("text 'scenario") and "reaches past the figure" in p for p in problems)


def test_the_footer_puts_legend_and_a_long_caption_apart_inside_the_canvas():
    fig, ax = traced()
    plotting.footer(fig, *ax.get_legend_handles_labels(), "scenario three_arms; " * 12)
    assert clashes(fig) == []
    assert "\n" in fig.texts[-1].get_text()      # wrapped to the width, not cut


@pytest.fixture(scope="module")
def info():
    return figures.figure_info(load_scenario("paper"), "offline simulation", source="paper")


def three_arm_run(**kwargs) -> RunArrays:
    r = run_arrays(**kwargs)
    return replace(r, e_FI=np.hstack([r.e_FI, 0.02 * np.cos(np.outer(r.t, [1.0, 3.0]))]),
                   F_Id=np.hstack([r.F_Id, np.zeros((r.size, 2))]))


@pytest.mark.parametrize("case", ["two runs", "a spike", "no F_Id", "three arms"])
def test_every_paper_figure_is_clear(case, info, tmp_path):
    runs = {"two runs": {"proposed": run_arrays(), "baseline": run_arrays(spike_at=2000, spike=0.5)},
            "a spike": {"proposed": run_arrays(spike_at=1500)},
            "no F_Id": {"recorded": run_arrays(with_F_Id=False)},
            "three arms": {"three_arms": three_arm_run()}}[case]
    k = next(iter(runs.values())).k
    draw = [figures.tracking_figure(runs, info), figures.error_figure(runs, info)]
    draw += [figures.internal_force_figure(runs, i, info if case != "no F_Id" else None) for i in range(k)]
    assert len(draw) == 2 + k
    for fig in draw:
        assert clashes(fig) == [], fig.texts[0].get_text() if fig.texts else ""
    names = [p.name for p in figures.paper_figures(runs, tmp_path, info)]
    assert names == figures.figure_files(k)
    assert names[-1] == f"fig{4 + k}_internal_force_error_arm{k}.png"


def test_run_all_draws_the_figures_of_the_collected_arrays(tmp_path):
    """run_all collects t, e and e_FI; its figures rebuild x and F_Id from the reference, as
    the offline run has them, and every one is clear."""
    from dualarm_ros.run_all import run_figures
    from dualarm_sim.simulation.simulator import simulate

    sc = load_scenario("three_arms")
    res = simulate(sc, duration=1.5)
    collected = RunArrays.from_result(res)
    collected = RunArrays(ticks=collected.ticks, t=collected.t, e=collected.e, e_FI=collected.e_FI,
                          tau=collected.tau)  # what run_all has: no x, x_d or F_Id
    arr = collected.with_reference(Reference(sc.reference))
    np.testing.assert_allclose(arr.x, res.x, atol=1e-12)
    np.testing.assert_allclose(arr.F_Id, res.F_Id, atol=1e-12)
    names = run_figures(tmp_path, sc, collected, "sim")
    assert names == figures.figure_files(3) and all((tmp_path / n).stat().st_size > 10_000 for n in names)
    empty = RunArrays(ticks=collected.ticks[:0], t=collected.t[:0], e=collected.e[:0], e_FI=collected.e_FI[:0],
                      tau=collected.tau[:0])
    assert run_figures(tmp_path / "none", sc, empty, "sim") == []


def test_the_animation_is_clear_at_its_first_and_last_frame_and_its_caption_fits(tmp_path):
    """One panel (analyze --animate) is 616 x 473 px, two (reproduce --animate) twice as wide;
    the caption stays one line, under the legend, nothing over the arms."""
    from PIL import Image

    from dualarm_sim.drawing.animation import PANEL_SIZE, animate, animation_figure, frame_indices, scenes_of_result
    from dualarm_sim.model.chain import MultiArmSystem
    from dualarm_sim.drawing.plotting import DPI
    from dualarm_sim.drawing.scene import object_box
    from dualarm_sim.simulation.simulator import simulate

    sc = load_scenario("three_arms")
    sc = sc.replace(sim=sc.sim.replace(duration=3.0))   # the arms' reach sets a wide, low panel
    res = simulate(sc)
    scenes = scenes_of_result(res, MultiArmSystem.from_scenario(sc), frame_indices(res.t.size, sc.sim.dt))
    caption = "scenario three_arms; Λ = 10, k_d = 50, K_I = 5; clock: sim clock (ROS graph, lockstep)"
    for k in (1, 2):
        fig, frame = animation_figure([("recorded run", scenes)] * k, object_box(sc), res.x_d[::20], caption)
        for j in (0, len(scenes) - 1):
            frame(j)
            assert clashes(fig) == [], (k, j)
        assert fig.texts[-1].get_text() == caption
        assert [h.get_label() for h in fig.legends[0].legend_handles] == ["reference path", "arm 1", "arm 2",
                                                                          "arm 3", "x_d"]
    info = animate([("recorded run", scenes)], object_box(sc), tmp_path / "a.gif", path=res.x_d[::20],
                   suptitle=caption)
    assert Image.open(info["path"]).size == (round(PANEL_SIZE[0] * DPI), round(PANEL_SIZE[1] * DPI)) == (616, 473)


@pytest.mark.parametrize("k", [2, 3])
def test_the_replay_figure_is_clear(k, tmp_path):
    from dualarm_sim.experiments.replay import Replayed, joint_names, replay_figure

    ticks = list(range(2000))
    t = np.asarray(ticks) * 1e-3
    recorded = [[np.sin(tt + i) for i in range(2 * k)] for tt in t]
    replayed = [[v + 1e-9 * np.cos(40.0 * tt) for v in row] for tt, row in zip(t, recorded)]
    res = Replayed(ticks=ticks, recorded=recorded, replayed=replayed)
    caption = "replay of bag run_1 on the sim clock, pairing recorded; " * 3
    fig = replay_figure(t, res, caption, k)
    assert clashes(fig) == []
    assert [h.get_label() for h in fig.legends[0].legend_handles] == joint_names(k)
    plotting.save(fig, tmp_path / "replay.png")


def test_the_study_figures_are_clear_and_their_axes_carry_units(tmp_path, monkeypatch):
    """A 120-run map (stability_map.yaml) of synthetic rows: every figure clear, the varied
    parameters' axes in their schema units, the blank cells marked."""
    from dualarm_sim.experiments.study import plots
    from dualarm_sim.experiments.study.results import METRICS
    from dualarm_sim.experiments.study.spec import load_spec
    spec = load_spec(Path(__file__).resolve().parents[1] / "config" / "studies" / "stability_map.yaml")
    rng = np.random.default_rng(0)
    rows = [{"run": run, "status": "diverged" if rng.random() < 0.3 else "ok", **spec.values(run),
             **{m: float(10 ** rng.uniform(-10, -3)) for m in METRICS}} for run in range(spec.n_runs)]
    saved = check_every_savefig(monkeypatch)
    names = plots.write_figures(spec, rows, {}, tmp_path)
    assert len(saved) == len(names) == 4 and names[-1] == "map_controller.K_I__sim.wrench_delay_steps.png"
    assert plots.axis_label("controller.K_I") == "controller.K_I (dimensionless)"
    assert plots.axis_label("sim.wrench_delay_steps") == "sim.wrench_delay_steps (periods)"
    assert plots.axis_label("arm2.link_masses") == "arm2.link_masses (kg)"
    assert plots.axis_label("controller.internal_force") == "controller.internal_force"


@pytest.mark.parametrize("scenario", ["paper", "robust"])
def test_the_figures_of_dualarm_sim_run_are_clear(scenario, tmp_path, monkeypatch):
    """The command itself, in this process: every figure it saves is measured first."""
    from dualarm_sim import run

    saved = check_every_savefig(monkeypatch)
    assert run.main(["--scenario", scenario, "--duration", "3", "-o", str(tmp_path)]) == 0
    assert [Path(p).name for p in saved] == figures.figure_files(2)


def test_run_of_three_arms_draws_a_figure_for_each_arm(tmp_path):
    """``dualarm_sim.run --scenario three_arms``: Figs. 3-4 and an internal-force figure of
    each of the three arms (fig7 is arm 3's)."""
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "dualarm_sim.run", "--scenario", "three_arms", "--duration", "1.5",
                        "-o", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    drawn = sorted(p.name for p in tmp_path.glob("fig*.png"))
    assert drawn == sorted(figures.figure_files(3)) and "fig7_internal_force_error_arm3.png" in drawn


def test_the_figure_arrays_need_no_matplotlib():
    """A plain install (no ``plot`` extra) still collects what the figures would draw."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "from dualarm_sim.params.scenario import load_scenario\n"
            "from dualarm_sim.experiments.reproduce import run_one\n"
            "m, arr = run_one(load_scenario('paper').with_overrides({'sim.duration': 0.2}))\n"
            "print(type(arr).__name__, arr.e_FI.shape, arr.x is not None and arr.F_Id is not None)\n"
            "import dualarm_sim.drawing.figures\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.stdout.strip() == "RunArrays (200, 4) True", r.stderr
    assert "ModuleNotFoundError: import of matplotlib halted" in r.stderr   # figures itself does need it
