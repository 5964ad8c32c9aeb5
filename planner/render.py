"""Figures (matplotlib, Agg) of a BEV mask with its skeleton, a NavGraph and paths. Callers
save them (`fig.savefig(path)`); nothing here writes files. World coordinates follow the raster
convention of `planner.voronoi` (row r -> y, column c -> x; y grows upwards in the figure)."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure   # a bare Figure renders with Agg; no pyplot state

from .navgraph import NavGraph
from .paths import PathResult


def _extent(shape: tuple[int, int], resolution: float, origin: tuple[float, float]) -> list[float]:
    h, w = shape
    return [origin[0], origin[0] + w * resolution, origin[1], origin[1] + h * resolution]


def draw_graph(ax, graph: NavGraph, floor: int | None = None) -> None:
    """Edges (nav grey, stairs green, interacts orange) and nodes (free blue, interactive red)."""
    keep = np.ones(len(graph), bool) if floor is None else graph.floor == floor
    s, d = graph.edge_index()
    colors = {"nav": "0.35", "stairs": "tab:green", "interacts": "tab:orange"}
    for kind, color in colors.items():
        sel = (graph.edge_kind == kind) & keep[s] & keep[d]
        if sel.any():
            segs = np.stack([graph.xyz[s[sel], :2], graph.xyz[d[sel], :2]], axis=1)
            ax.add_collection(LineCollection(segs, colors=color, linewidths=0.8))
    free = keep & (graph.kind == "free")
    inter = keep & (graph.kind == "interactive")
    ax.scatter(graph.xyz[free, 0], graph.xyz[free, 1], s=6, c="tab:blue", zorder=3)
    ax.scatter(graph.xyz[inter, 0], graph.xyz[inter, 1], s=40, c="tab:red", marker="s", zorder=4)
    for i in np.flatnonzero(inter):
        ax.annotate(str(graph.object_label[i]), graph.xyz[i, :2], fontsize=6, color="tab:red")


def draw_path(ax, result: PathResult, color: str = "magenta", label: str | None = None) -> None:
    if len(result.waypoints):
        ax.plot(result.waypoints[:, 0], result.waypoints[:, 1], "-", color=color, lw=2,
                label=label, zorder=5)
        ax.plot(*result.waypoints[0, :2], "o", color=color, zorder=6)
        ax.plot(*result.waypoints[-1, :2], "*", color=color, ms=10, zorder=6)


def render(mask: np.ndarray | None, resolution: float, origin: tuple[float, float], *,
           skeleton: np.ndarray | None = None, graph: NavGraph | None = None,
           paths: Sequence[tuple[PathResult, str]] = (), floor: int | None = None,
           title: str = "") -> Figure:
    """Mask (free white, blocked dark), skeleton pixels (yellow), graph and (path, colour) pairs."""
    fig = Figure(figsize=(7, 7), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    if mask is not None:
        ext = _extent(mask.shape, resolution, origin)
        ax.imshow(np.asarray(mask, bool), cmap="gray", origin="lower", extent=ext, vmin=0, vmax=1)
        if skeleton is not None:
            sk = np.ma.masked_where(~np.asarray(skeleton, bool), np.ones(mask.shape))
            ax.imshow(sk, cmap="autumn_r", origin="lower", extent=ext, alpha=0.8, interpolation="nearest")
    if graph is not None:
        draw_graph(ax, graph, floor)
    for result, color in paths:
        draw_path(ax, result, color, f"{'refined' if result.refined else 'path'} {result.length:.2f} m")
    if paths:
        ax.legend(loc="upper right", fontsize=7)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return fig


__all__ = ["render", "draw_graph", "draw_path"]
