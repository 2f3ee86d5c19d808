"""The figures the commands themselves save, each measured before it is written
(tests/figure_check.py): nothing over the data or another label, the caption there."""

from __future__ import annotations

from pathlib import Path

import pytest

from dualarm_sim.drawing import figures
from figure_check import check_every_savefig

CAPTION = ("scenario ", "clock: offline simulation, dt 1 ms", "shaded: metric window t > 1 s")


def test_run_of_three_arms_saves_clear_figures_with_their_caption(tmp_path, monkeypatch):
    """Fig. 6's legend once sat over the caption; fig7 is arm 3's."""
    from dualarm_sim import run

    saved = check_every_savefig(monkeypatch, caption=CAPTION + ("scenario three_arms;",))
    assert run.main(["--scenario", "three_arms", "--duration", "3", "-o", str(tmp_path)]) == 0
    assert [Path(p).name for p in saved] == figures.figure_files(3)


@pytest.mark.slow
def test_reproduce_of_30_s_saves_clear_figures(tmp_path, monkeypatch):
    """The whole 30 s: Fig. 5's zoom inset once covered paper_minimal's trace from t = 17 s on."""
    from dualarm_sim.experiments import reproduce

    saved = check_every_savefig(monkeypatch, caption=CAPTION)
    assert reproduce.main(["--duration", "30", "--jobs", "1", "-o", str(tmp_path)]) == 0
    assert set(figures.figure_files(2)) <= {Path(p).name for p in saved}
