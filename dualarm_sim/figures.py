"""The paper's Figs. 3-6 from arrays: position tracking, tracking error, internal-force error.

Needs the ``plot`` extra (matplotlib); uses the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def paper_figures(runs: dict, out_dir: str | Path) -> list[Path]:
    """Write fig3..fig6 PNGs comparing runs.

    Parameters
    ----------
    runs : dict label -> dict with arrays ``t`` (N,), ``x`` (N, 2), ``x_d`` (N, 2),
        ``e_FI`` (N, 2k)
    out_dir : path

    Returns
    -------
    list of Path
        The files written.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    first = next(iter(runs.values()))

    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(first["t"], first["x_d"][:, j], "k--", lw=1.2, label="desired")
        for label, r in runs.items():
            ax.plot(r["t"], r["x"][:, j], lw=1.0, label=label)
        ax.set_ylabel(f"x{j + 1} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Fig. 3: position tracking")
    files.append(_save(fig, out / "fig3_position_tracking.png", plt))

    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for j, ax in enumerate(axes):
        for label, r in runs.items():
            ax.plot(r["t"], r["x"][:, j] - r["x_d"][:, j], lw=1.0, label=label)
        ax.set_ylabel(f"e{j + 1} (m)")
        ax.set_yscale("symlog", linthresh=1e-5)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Fig. 4: position tracking error (symlog, linear below 1e-5 m)")
    files.append(_save(fig, out / "fig4_tracking_error.png", plt))

    k = first["e_FI"].shape[1] // 2
    for i in range(min(k, 2)):
        fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for j, ax in enumerate(axes):
            for label, r in runs.items():
                ax.plot(r["t"], r["e_FI"][:, 2 * i + j], lw=1.0, label=label)
            ax.set_ylabel(f"e_FI{2 * i + j + 1} (N)")
            ax.grid(alpha=0.3)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("t (s)")
        fig.suptitle(f"Fig. {5 + i}: internal-force error, arm {i + 1}")
        files.append(_save(fig, out / f"fig{5 + i}_internal_force_error_arm{i + 1}.png", plt))
    return files


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def result_arrays(res) -> dict:
    """The arrays :func:`paper_figures` needs, from a SimResult."""
    return {"t": res.t, "x": res.x, "x_d": res.x_d, "e_FI": np.asarray(res.e_FI)}
