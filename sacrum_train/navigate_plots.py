"""Pictures of off-grid navigation: probe trajectories over a subject's sacrum map, one panel per noise level.

Drawn as `plots` draws grids: along the spine (the columns' direction) on the x axis, across (the rows') on
the y axis with row 0 at the top; figures are built without pyplot (Agg canvas).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sacrum_data.synth.scene import GOAL_FRACTION
from sacrum_train.navigate import parse_path
from sacrum_train.probe import ProbeSubject

_GOAL_COLOUR = "#e6007e"
_DPI = 110


def plot_trajectories(path: Path | str, subject: ProbeSubject, records: pd.DataFrame, count: int = 8) -> Path:
    """Trajectories of `count` runs of `subject` (the same starts in every panel) over its sacrum map.

    Args:
        records: off-grid run records (`navigate.navigate_subject`), any number of noise levels and subjects;
            those of `subject` are drawn.
        count: runs per panel, spread evenly over the subject's start poses.

    Returns:
        The PNG's path.
    """
    from matplotlib.figure import Figure

    mine = records[records["subject_index"] == subject.index]
    levels = list(dict.fromkeys(mine["noise_mm"].tolist())) or [0.0]
    g, sacrum = subject.geometry, subject.sacrum
    x0, x1, y0, y1 = g.area_mm()
    width = 4.2 * (y1 - y0) / max(x1 - x0, 1.0) + 0.8
    fig = Figure(figsize=(min(width, 6.0) * len(levels), 4.4), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, len(levels), squeeze=False)[0]
    extent = (sacrum.y_mm[0], sacrum.y_mm[-1], sacrum.x_mm[0], sacrum.x_mm[-1])
    for ax, level in zip(axes, levels, strict=True):
        ax.imshow(
            sacrum.f_sacrum.T, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=2.5, aspect="equal"
        )
        ax.contour(
            sacrum.y_mm,
            sacrum.x_mm,
            sacrum.f_sacrum.T,
            levels=[GOAL_FRACTION],
            colors=_GOAL_COLOUR,
            linewidths=1.2,
        )
        for edge in np.arange(-0.5, g.rows, 1.0):
            ax.axhline(g.to_mm(edge, 0.0)[0], color="#9bb", linewidth=0.4)
        for edge in np.arange(-0.5, g.cols, 1.0):
            ax.axvline(g.to_mm(0.0, edge)[1], color="#9bb", linewidth=0.4)
        runs = mine[mine["noise_mm"] == level].reset_index(drop=True)
        picks: list[int] = (
            np.unique(np.linspace(0, len(runs) - 1, min(count, len(runs))).round()).astype(int).tolist()
        )
        for n, i in enumerate(picks):
            run = runs.iloc[int(i)]
            points = parse_path(run["path_patient_mm"])
            colour = f"C{n % 10}"
            ax.plot(points[:, 1], points[:, 0], "-", color=colour, linewidth=1.2, alpha=0.9)
            ax.plot(points[0, 1], points[0, 0], "o", color=colour, markersize=4)
            end = (
                ("*", "#1a9850")
                if run["success"]
                else (("x", "#d73027") if run["stopped"] else ("s", "#777"))
            )
            ax.plot(points[-1, 1], points[-1, 0], end[0], color=end[1], markersize=8, markerfacecolor="none")
        reach = float(runs["success"].mean()) if len(runs) else float("nan")
        ax.set_title(f"{subject.subject_id}, noise {level:g} mm: reach {reach:.0%}", fontsize=9)
        ax.set_xlim(y0 - 5, y1 + 5)
        ax.set_ylim(*((x1 + 5, x0 - 5) if g.row_step_mm > 0 else (x0 - 5, x1 + 5)))
        ax.set_xlabel("along the spine Y (mm, cranial right)", fontsize=8)
        ax.set_ylabel("across X (mm, row 0 at the top)", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(
        "Off-grid runs over the truth's sacrum fraction (magenta: 0.25, the sacrum's edge)\n"
        "o start, * stop over the sacrum, x stop elsewhere, square: no stop",
        fontsize=8,
    )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out
