"""Pictures of a grid map (matplotlib, Agg backend): walls, bombs, goals, regions, the agent,
and optionally a visit heat map. Used by ``GridWorld.render`` and the experiment plots."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.atomic import write_bytes_atomic
from ltlshield.envs.gridmap import Cell, GridMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

GOAL_COLOURS = {"pink": "#ff9ecf", "blue": "#6f9dff", "green": "#66cc66", "yellow": "#ffe45c"}


def _colour(name: str, fallback: str = "#bbbbbb") -> str:
    from matplotlib import colors

    if name in GOAL_COLOURS:
        return GOAL_COLOURS[name]
    return name if colors.is_color_like(name) else fallback


def draw_map(
    ax: Axes,
    gmap: GridMap,
    *,
    heat: np.ndarray | None = None,
    agent: Cell | None = None,
    title: str | None = None,
    legend: bool = False,
) -> None:
    """Draw ``gmap`` on ``ax``; ``heat`` is a (height, width) array of visit counts (square-root
    colour scale: routes stand out, rarely visited cells stay visible)."""
    from matplotlib.colors import PowerNorm
    from matplotlib.patches import Circle, Patch, Rectangle

    w, h = gmap.width, gmap.height
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(w) + 0.5, [str(x) for x in range(w)], fontsize=7)
    ax.set_yticks(np.arange(h) + 0.5, [str(y) for y in range(h)], fontsize=7)
    ax.tick_params(length=0)
    heat_on = heat is not None and heat.max() > 0
    if heat_on:
        assert heat is not None
        masked = np.ma.masked_less_equal(heat.astype(float), 0)
        ax.imshow(
            masked, extent=(0, w, h, 0), cmap="Blues", alpha=0.95,
            norm=PowerNorm(0.5, vmin=0.0, vmax=max(float(heat.max()), 1.0)),
            interpolation="nearest",
        )  # fmt: skip
    # with a heat map, regions and goals are outlined so the visit colours stay readable
    for region in gmap.regions:
        for x, y in region.cells:
            if heat_on:
                ax.add_patch(
                    Rectangle((x + 0.04, y + 0.04), 0.92, 0.92, fill=False,
                              ec=_colour(region.name), lw=2.2)
                )  # fmt: skip
            else:
                ax.add_patch(Rectangle((x, y), 1, 1, color=_colour(region.name), alpha=0.45, lw=0))
    for colour, cells in gmap.goals:
        for x, y in cells:
            if heat_on:
                ax.add_patch(
                    Rectangle((x + 0.12, y + 0.12), 0.76, 0.76, fill=False,
                              ec=_colour(colour), lw=2.5, hatch="//")
                )  # fmt: skip
            else:
                ax.add_patch(
                    Rectangle((x + 0.08, y + 0.08), 0.84, 0.84, color=_colour(colour), lw=0)
                )
    for x, y in gmap.walls:
        ax.add_patch(Rectangle((x, y), 1, 1, color="#222222", lw=0))
    for x, y in gmap.bombs:
        ax.add_patch(Circle((x + 0.5, y + 0.5), 0.3, color="#d62728"))
        ax.text(x + 0.5, y + 0.53, "*", ha="center", va="center", color="white", fontsize=12)
    sx, sy = gmap.start
    ax.text(sx + 0.5, sy + 0.5, "S", ha="center", va="center", fontsize=10, weight="bold")
    if agent is not None:
        ax.add_patch(Circle((agent[0] + 0.5, agent[1] + 0.5), 0.22, color="#e41a1c", ec="k"))
    for k in range(w + 1):
        ax.axvline(k, color="#999999", lw=0.5)
    for k in range(h + 1):
        ax.axhline(k, color="#999999", lw=0.5)
    if title:
        ax.set_title(title, fontsize=9)
    if legend:
        handles: list[Any] = [Patch(color=_colour(c), label=c) for c, _ in gmap.goals]
        handles += [
            Patch(color=_colour(r.name), alpha=0.45, label=f"{r.name}: fail {r.fail:g}")
            for r in gmap.regions
        ]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=7)


def _figure(
    n: int = 1, size: float = 3.6, extra_width: float = 0.0, aspect: float = 1.0
) -> tuple[Figure, Sequence[Axes]]:
    """``n`` map panels of height ``size`` inches and width ``size * aspect`` (the map's
    width / height), side by side, or two per row for wide maps."""
    from matplotlib.figure import Figure

    cols = n if aspect <= 1.5 or n <= 1 else 2
    rows = -(-n // cols)
    fig = Figure(figsize=(size * aspect * cols + extra_width, size * rows), dpi=110)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_axis_off()
    return fig, list(axes[:n])


def _aspect(gmap: GridMap) -> float:
    return max(1.0, gmap.width / gmap.height)


def figure_png(fig: Figure) -> bytes:
    """Encode a matplotlib figure as PNG bytes (Agg canvas, no global pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    return buf.getvalue()


def render_rgb(gmap: GridMap, *, agent: Cell | None = None) -> np.ndarray:
    """An RGB array (H, W, 3) of the map with the agent, for ``GridWorld.render``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, (ax,) = _figure(1, aspect=_aspect(gmap))
    draw_map(ax, gmap, agent=agent)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def save_map_png(
    gmap: GridMap,
    path: str | os.PathLike[str],
    *,
    heat: np.ndarray | None = None,
    agent: Cell | None = None,
    title: str | None = None,
) -> None:
    """Write a picture of the map (with legend) as PNG, atomically."""
    fig, (ax,) = _figure(1, size=4.0, extra_width=1.6, aspect=_aspect(gmap))
    draw_map(ax, gmap, heat=heat, agent=agent, title=title, legend=True)
    write_bytes_atomic(path, figure_png(fig))


def save_heatmaps_png(
    gmap: GridMap, path: str | os.PathLike[str], heats: Sequence[tuple[str, np.ndarray]]
) -> None:
    """One map panel per (title, visit counts) pair, side by side, as PNG."""
    fig, axes = _figure(len(heats), size=3.4, aspect=_aspect(gmap))
    for ax, (title, heat) in zip(axes, heats, strict=True):
        draw_map(ax, gmap, heat=heat, title=title)
    write_bytes_atomic(path, figure_png(fig))
