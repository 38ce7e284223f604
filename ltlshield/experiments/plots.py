"""Plots of a comparison: learning curves (cycles and cumulative violations, one line per
configuration: mean over seeds, band = min..max) and visit heat maps per configuration."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from ltlshield.atomic import write_bytes_atomic
from ltlshield.envs.gridmap import GridMap
from ltlshield.envs.render import figure_png, save_heatmaps_png
from ltlshield.experiments.train import RunResult, visits_grid

COLOURS = {"none": "#7f7f7f", "offline": "#1f77b4", "online": "#2ca02c", "oracle": "#d62728"}


def save_learning_curves(runs: Sequence[RunResult], path: str | os.PathLike[str]) -> None:
    """Two panels against training steps: completed goal cycles and cumulative violations."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.6), dpi=110)
    ax_r, ax_v = fig.subplots(1, 2)
    for kind in dict.fromkeys(r.shield for r in runs):
        rs = [r for r in runs if r.shield == kind]
        steps = np.asarray(rs[0].curve_steps)
        colour = COLOURS.get(kind)
        for ax, attr in ((ax_r, "curve_cycles"), (ax_v, "curve_violations")):
            data = np.asarray([getattr(r, attr) for r in rs], dtype=float)
            ax.plot(steps, data.mean(axis=0), label=f"{kind} ({len(rs)} seeds)", color=colour)
            ax.fill_between(steps, data.min(axis=0), data.max(axis=0), color=colour, alpha=0.15)
    ax_r.set_title("completed goal cycles (= cumulative reward)", fontsize=9)
    ax_v.set_title("cumulative violations (episodes lost)", fontsize=9)
    for ax in (ax_r, ax_v):
        ax.set_xlabel("training step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    ax_v.legend(fontsize=7, loc="upper left")
    write_bytes_atomic(path, figure_png(fig))


def save_heatmaps(runs: Sequence[RunResult], gmap: GridMap, path: str | os.PathLike[str]) -> None:
    """The map once per configuration with the visits of all its seeds (square-root scale)."""
    heats = []
    for kind in dict.fromkeys(r.shield for r in runs):
        rs = [r for r in runs if r.shield == kind]
        heats.append((f"{kind}: visits, {len(rs)} seeds", sum(visits_grid(r, gmap) for r in rs)))
    save_heatmaps_png(gmap, path, heats)  # type: ignore[arg-type]
