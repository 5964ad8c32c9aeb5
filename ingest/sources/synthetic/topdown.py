"""Top-down figure of a house and its ground truth: rooms coloured by type and labelled, walls,
doorways, furniture, movable obstacles (red, hatched) and fixed look-alikes (black, crossed),
stairs, and optionally a scan trajectory. One panel per floor."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
import numpy as np  # noqa: E402

from .categories import FLOOR_COLOURS  # noqa: E402
from .ground_truth import free_space  # noqa: E402
from .model import House, Obstacle  # noqa: E402


def _rect(ax, x0, y0, x1, y1, **kw) -> None:
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, **kw))


def draw_floor(ax, house: House, level: int, poses: np.ndarray | None = None,
               show_free: bool = True) -> None:
    x0, y0, x1, y1 = house.footprint
    if show_free:
        fs = free_space(house, level, "all")
        h, w = fs.mask.shape
        ox, oy = fs.origin
        ax.imshow(fs.mask, origin="lower", cmap="Greens", alpha=0.18, vmin=0, vmax=1.5,
                  extent=(ox, ox + w * fs.resolution, oy, oy + h * fs.resolution), zorder=1)
    for r in house.rooms_on(level):
        bx0, by0, bx1, by1 = r.bounds
        _rect(ax, bx0, by0, bx1, by1, facecolor=FLOOR_COLOURS[r.type], alpha=0.35, edgecolor="none", zorder=0)
        ax.text(*r.center, f"{r.name}\n#{r.id}", ha="center", va="center", fontsize=6.5, zorder=6,
                bbox=dict(facecolor="white", alpha=0.6, edgecolor="none", pad=1))
    for s in house.structure:
        if s.floor != level:
            continue
        if s.kind == "wall" and s.bbox_min[2] < house.floors[level].z + 0.5:
            _rect(ax, s.bbox_min[0], s.bbox_min[1], s.bbox_max[0], s.bbox_max[1], facecolor="0.2", zorder=3)
        elif s.kind == "railing":
            _rect(ax, s.bbox_min[0], s.bbox_min[1], s.bbox_max[0], s.bbox_max[1], facecolor="0.4", zorder=3)
    for st in house.stairs:
        if level in (st.floor_from, st.floor_to):
            sx0, sy0, sx1, sy1 = st.footprint
            _rect(ax, sx0, sy0, sx1, sy1, facecolor="none", edgecolor="saddlebrown", hatch="||", zorder=2)
            ax.annotate("", xy=(sx1, (sy0 + sy1) / 2), xytext=(sx0, (sy0 + sy1) / 2), zorder=4,
                        arrowprops=dict(arrowstyle="->", color="saddlebrown"))
            ax.text(sx0, sy1, f" stairs {st.floor_from}->{st.floor_to}", fontsize=6, color="saddlebrown", va="bottom")
    for d in house.doors:
        if d.floor == level:
            ax.plot(*d.center, marker="s", ms=3, color="orange", zorder=4)
    for o in house.objects:
        if o.floor != level:
            continue
        (ox0, oy0, _), (ox1, oy1, _) = o.bbox_min, o.bbox_max
        if isinstance(o, Obstacle):
            edge, hatch = ("red", "////") if o.movable else ("black", "xx")
            kw = dict(facecolor=o.color, edgecolor=edge, hatch=hatch, lw=1.5, zorder=5)
            if o.shape == "sphere":
                ax.add_patch(Circle(((ox0 + ox1) / 2, (oy0 + oy1) / 2), (ox1 - ox0) / 2, **kw))
            else:
                _rect(ax, ox0, oy0, ox1, oy1, **kw)
            ax.text(ox1, oy1, f"{o.label}{'' if o.movable else ' (fixed)'}", fontsize=5.5, zorder=7,
                    color=edge)
        else:
            _rect(ax, ox0, oy0, ox1, oy1, facecolor=o.color, edgecolor="0.3", lw=0.5, zorder=4)
            ax.text((ox0 + ox1) / 2, (oy0 + oy1) / 2, o.label, fontsize=4.5, ha="center", va="center",
                    zorder=5, color="0.15")
    if poses is not None and len(poses):
        z = house.floors[level].z
        top = house.floors[level + 1].z if level + 1 < len(house.floors) else np.inf
        on = (poses[:, 2, 3] >= z) & (poses[:, 2, 3] < top)
        p = poses[on]
        if len(p):
            ax.plot(p[:, 0, 3], p[:, 1, 3], "-", color="tab:blue", lw=0.8, zorder=8)
            step = max(1, len(p) // 60)
            ax.quiver(p[::step, 0, 3], p[::step, 1, 3], p[::step, 0, 2], p[::step, 1, 2], color="tab:blue",
                      scale=30, width=0.003, zorder=8)
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")
    ax.set_title(f"floor {level} (z = {house.floors[level].z:.2f} m)", fontsize=9)
    ax.tick_params(labelsize=7)


def plot_house(house: House, out: str | Path, poses: np.ndarray | None = None) -> Path:
    n = len(house.floors)
    x0, y0, x1, y1 = house.footprint
    w = 7.0
    h = w * (y1 - y0 + 1) / (x1 - x0 + 1)
    fig, axes = plt.subplots(n, 1, figsize=(w, h * n + 0.6), squeeze=False)
    for level in range(n):
        draw_floor(axes[level, 0], house, level, poses)
    p = house.params
    fig.suptitle(f"seed {house.seed}, {p['mode']}, {len(house.rooms)} rooms, "
                 f"{len(house.movable_obstacles)} movable obstacles, "
                 f"{len(house.obstacles) - len(house.movable_obstacles)} fixed look-alikes", fontsize=9)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=150)
    plt.close(fig)
    return out
