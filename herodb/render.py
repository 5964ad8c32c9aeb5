"""Top-down PNG of a stored scene version, one panel per floor: the floor map (free, occupied,
unknown), the stored points in their colours, room polygons with labels, object boxes (movable
ones red), the nav graph, highlighted nodes and a planned path with the obstacles it moves."""
from __future__ import annotations

import io
from typing import TYPE_CHECKING, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle

from herodb.errors import InvalidArgument, NotFound
from planner.render import draw_graph, draw_path

if TYPE_CHECKING:
    import planner
    from herodb.scene import Scene

HIGHLIGHT = "deepskyblue"
MOVED = "magenta"
_ROOM_COLOURS = ("#fbb4ae", "#b3cde3", "#ccebc5", "#decbe4", "#fed9a6", "#ffffcc", "#e5d8bd",
                 "#fddaec")


def render_map(scene: "Scene", *, level: int | None = None,
               path: tuple[Sequence[float], Sequence[float]] | None = None,
               highlight: Sequence[int] = (), dpi: int = 110
               ) -> tuple[bytes, "planner.PathResult | None"]:
    """PNG bytes of the scene's floors (only floor `level` when given), and the path planned
    between the two points of `path` (interactive) when given."""
    floors = sorted(scene.table("floors").to_pylist(), key=lambda f: f["level"])
    if level is not None:
        floors = [f for f in floors if f["level"] == level]
        if not floors:
            raise NotFound(f"scene {scene.name!r} v{scene.version} has no floor level {level}")
    if not floors:
        raise NotFound(f"scene {scene.name!r} v{scene.version} has no floors to draw")
    rooms = scene.table("rooms").to_pylist()
    objects = scene.table("objects").to_pylist()
    navnodes = scene.table("navnodes").to_pylist()
    wanted = {int(i) for i in highlight}
    known = {r["room_id"] for r in rooms} | {o["object_id"] for o in objects} | {
        n["navnode_id"] for n in navnodes}
    if wanted - known:
        raise NotFound(f"highlight: no room, object or nav node {sorted(wanted - known)} in "
                       f"scene {scene.name!r} v{scene.version}")
    result = None
    if path is not None:
        result = scene.plan_path(tuple(path[0]), tuple(path[1]), interactive=True)
    graph = scene.nav_graph() if navnodes else None
    moved = {i.object_id for i in result.interactions} if result is not None else set()
    fig = Figure(figsize=(7 * len(floors), 7.4))
    aspect = 0.0          # height / width of the tallest panel, to size the figure
    for k, fl in enumerate(floors):
        ax = fig.add_subplot(1, len(floors), k + 1)
        fid = fl["floor_id"]
        _floor_map(ax, scene, fid)
        _points(ax, scene, fid, rooms, objects)
        for j, r in enumerate(x for x in rooms if x["floor_id"] == fid):
            _room(ax, r, _ROOM_COLOURS[j % len(_ROOM_COLOURS)], r["room_id"] in wanted)
        for o in objects:
            if o["floor_id"] == fid:
                _object(ax, o, o["object_id"] in wanted, o["object_id"] in moved)
        if graph is not None:
            draw_graph(ax, graph, floor=fid)
        for n in navnodes:
            if n["navnode_id"] in wanted and n["floor_id"] == fid:
                ax.plot(n["x"], n["y"], "o", ms=12, mfc="none", mec=HIGHLIGHT, mew=2.5, zorder=7)
        if result is not None:
            _path(ax, result, graph, fid)
        ax.set_aspect("equal")
        ax.autoscale_view()
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        aspect = max(aspect, (y1 - y0) / max(x1 - x0, 1e-6))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{fl['name'] or 'floor'} (level {fl['level']}, z {fl['z_floor']:.2f}.."
                     f"{fl['z_ceiling']:.2f} m)", fontsize=9)
    fig.set_size_inches(7 * len(floors), min(max(7 * aspect, 3.0), 12.0) + 0.9)
    fig.suptitle(_title(scene, result), fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue(), result


def _title(scene: "Scene", result) -> str:
    title = f"{scene.name} v{scene.version}"
    if result is None:
        return title
    if not result.reachable:
        return f"{title}: goal unreachable ({result.message})"
    moved = ", ".join(f"{i.label} #{i.object_id}" for i in result.interactions) or "nothing"
    return f"{title}: path {result.length:.2f} m, moves {moved}"


def _floor_map(ax, scene: "Scene", floor_id: int) -> None:
    try:
        fmap = scene.floor_map(floor_id)
    except NotFound:
        return
    h, w = fmap.occupancy.shape
    ext = [fmap.origin[0], fmap.origin[0] + w * fmap.resolution,
           fmap.origin[1], fmap.origin[1] + h * fmap.resolution]
    shade = np.where(fmap.occupancy == 1, 0.35, np.where(fmap.occupancy == 0, 1.0, 0.8))
    ax.imshow(shade, cmap="gray", vmin=0, vmax=1, origin="lower", extent=ext,
              interpolation="nearest", zorder=0)
    nav = np.ma.masked_equal(fmap.navigable.astype(np.uint8), 0)
    ax.imshow(nav, cmap="Greens", vmin=0, vmax=4, origin="lower", extent=ext, alpha=0.35,
              interpolation="nearest", zorder=0.5)


def _points(ax, scene: "Scene", floor_id: int, rooms: list[dict], objects: list[dict]) -> None:
    """The floor's stored points, lowest first so that what is on top shows."""
    parts = [scene.points("floor", floor_id)]
    parts += [scene.points("room", r["room_id"]) for r in rooms if r["floor_id"] == floor_id]
    parts += [scene.points("object", o["object_id"]) for o in objects
              if o["floor_id"] == floor_id]
    xyz = np.concatenate([p[0] for p in parts])
    rgb = np.concatenate([p[1] for p in parts])
    if not len(xyz):
        return
    order = np.argsort(xyz[:, 2])
    ax.scatter(xyz[order, 0], xyz[order, 1], c=rgb[order] / 255.0, s=2.5, marker="s",
               linewidths=0, alpha=0.85, zorder=1.7, rasterized=True)


def _room(ax, r: dict, colour: str, highlighted: bool) -> None:
    poly = np.asarray(r["polygon"], np.float64)
    ax.add_patch(Polygon(poly, closed=True, fc=colour, alpha=0.35, ec="none", zorder=1.5))
    ax.add_patch(Polygon(poly, closed=True, fill=False, zorder=2,
                         ec=HIGHLIGHT if highlighted else "0.3", lw=3 if highlighted else 0.8))
    cx, cy = r["centroid"][0], r["centroid"][1]
    ax.text(cx, cy, f"{r['label'] or 'room'} #{r['room_id']}", ha="center", fontsize=8,
            weight="bold", color="0.15", zorder=8)


def _object(ax, o: dict, highlighted: bool, moved: bool) -> None:
    lo, hi = o["bbox_min"], o["bbox_max"]
    colour = MOVED if moved else "red" if o["movable"] else "tab:brown"
    ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], zorder=2.5,
                           fill=moved, alpha=0.9 if not moved else 0.45, ec=colour, fc=colour,
                           lw=1.6 if o["movable"] or moved else 0.6))
    if highlighted:
        ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False,
                               ec=HIGHLIGHT, lw=3, zorder=7))
    if o["label"] and (o["movable"] or highlighted or moved):
        ax.text(lo[0], hi[1], f"{o['label']} #{o['object_id']}" + (" (moved)" if moved else ""),
                fontsize=7, color=HIGHLIGHT if highlighted else colour, zorder=8)


def _path(ax, result, graph, floor_id: int) -> None:
    if not result.reachable or graph is None:
        return
    on_floor = graph.floor[graph.index_of(result.node_ids)] == floor_id
    if on_floor.any():
        draw_path(ax, result, MOVED if result.interactions else "darkorange",
                  f"path {result.length:.2f} m")
        ax.legend(loc="upper right", fontsize=7)


def parse_path(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """`X,Y,Z:X,Y,Z` -> (start, goal)."""
    ends = text.split(":")
    try:
        pts = [tuple(float(v) for v in e.split(",")) for e in ends]
    except ValueError:
        pts = []
    if len(pts) != 2 or any(len(p) != 3 or not np.isfinite(p).all() for p in pts):
        raise InvalidArgument(f"expected X,Y,Z:X,Y,Z, got {text!r}", field="path")
    return pts[0], pts[1]
