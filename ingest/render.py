"""Top-down PNG of what an ingest built, one panel per floor: rooms coloured with their labels,
walls, navigable area, object boxes (movable ones in red), the nav graph and its interactive
nodes."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ingest.pipeline import IngestResult
from planner.render import draw_graph


def render_result(result: IngestResult, path: str | Path, title: str = "") -> Path:
    n = len(result.layouts)
    fig = Figure(figsize=(7 * n, 7))
    movable = {k for nav in result.navigation if nav.update is not None
               for i, k in enumerate(nav.candidates) if nav.update.confirmed[i]}
    for f, layout in enumerate(result.layouts):
        ax = fig.add_subplot(1, n, f + 1)
        g = layout.grid
        extent = [g.origin[0], g.origin[0] + g.shape[1] * g.resolution,
                  g.origin[1], g.origin[1] + g.shape[0] * g.resolution]
        rooms = np.ma.masked_equal(layout.labels, 0)
        ax.imshow(rooms, origin="lower", extent=extent, cmap="Pastel1", interpolation="nearest",
                  vmin=1, vmax=max(9, int(layout.labels.max())))
        nav = result.navigation[f]
        ax.imshow(np.ma.masked_equal(nav.area.navigable.astype(np.uint8), 0), origin="lower",
                  extent=extent, cmap="Greys", alpha=0.25, vmin=0, vmax=1, interpolation="nearest")
        ax.imshow(np.ma.masked_equal(layout.wall.astype(np.uint8), 0), origin="lower", extent=extent,
                  cmap="gray_r", vmin=0, vmax=1, interpolation="nearest")
        for room in layout.rooms:
            ax.text(room.centroid[0], room.centroid[1], room.label or "room", ha="center",
                    fontsize=9, weight="bold", color="0.2")
        for k, obj in enumerate(result.objects.objects):
            if result.object_rooms[k][0] != f:
                continue
            lo, hi = obj.bbox_min, obj.bbox_max
            red = k in movable
            ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False,
                                   lw=1.6 if red else 0.6, ec="red" if red else "tab:brown"))
            if red or obj.label:
                ax.text(lo[0], hi[1], obj.label or "", fontsize=5 if not red else 7,
                        color="red" if red else "tab:brown")
        draw_graph(ax, nav.graph)
        fl = result.floors[f]
        ax.set_title(f"floor {fl.level} (z {fl.z_floor:.2f}..{fl.z_ceiling:.2f} m): "
                     f"{len(layout.rooms)} rooms, {len(nav.graph)} nav nodes")
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out
