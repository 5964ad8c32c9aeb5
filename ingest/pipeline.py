"""The ingest pipeline: source -> fusion -> floors -> rooms -> objects -> room semantics ->
navigation -> one `SceneGraph` (ids unique across layers), with stats.

Progress goes through one callback `progress(stage, done, total, message)`; the CLI draws a bar
per stage and the server streams it.
"""
from __future__ import annotations

import time
import tracemalloc
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from herodb import model as m
from herodb.errors import FailedPrecondition
from ingest.background import in_background
from ingest.config import IngestConfig
from ingest.floors import FloorInterval, detect_floors
from ingest.fusion import FusedCloud, fuse, from_point_cloud
from ingest.navigation import FloorNavigation, build_navigation, make_verifier, stairs_links
from ingest.pointsets import owners, point_sets
from ingest.rooms import FloorLayout, RoomRegion, describe_rooms, segment_rooms
from ingest.visibility import RoomViews, assign_views, room_embedding


Progress = Callable[[str, int, int, str], None]
STAGES = ("fusion", "floors", "rooms", "objects", "semantics", "navigation", "graph")


@dataclass
class IngestResult:
    graph: m.SceneGraph
    cloud: FusedCloud
    floors: list[FloorInterval]
    layouts: list[FloorLayout]
    objects: Any                      # ingest.objects.ObjectResult
    navigation: list[FloorNavigation]
    room_views: RoomViews
    object_rooms: list[tuple[int, int | None]]   # (floor index, flat room index) per object
    timings: dict[str, float] = field(default_factory=dict)
    peak_memory: dict[str, int] = field(default_factory=dict)   # bytes per stage (tracemalloc)
    cpu: dict[str, float] = field(default_factory=dict)   # process CPU seconds per stage


class _Stages:
    """Times each stage (and its peak traced memory when tracing is on) and reports progress."""

    def __init__(self, progress: Progress | None) -> None:
        self.progress = progress or (lambda stage, done, total, message: None)
        self.timings: dict[str, float] = {}
        self.cpu: dict[str, float] = {}      # all threads' (a stage beside the verifier's load pays it)
        self.peaks: dict[str, int] = {}

    def run(self, stage: str, fn: Callable[[], Any], message: str = "") -> Any:
        self.progress(stage, 0, 1, message)
        if tracemalloc.is_tracing():
            tracemalloc.reset_peak()
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        self.timings[stage] = time.perf_counter() - t0
        self.cpu[stage] = time.process_time() - c0
        if tracemalloc.is_tracing():
            self.peaks[stage] = tracemalloc.get_traced_memory()[1]
        self.progress(stage, 1, 1, f"{self.timings[stage]:.1f} s")
        return out


def run_pipeline(source, config: IngestConfig | None = None, *, embedder=None,
                 mask_provider=None, verifier=None, progress: Progress | None = None
                 ) -> IngestResult:
    """Build the scene graph of an opened source (see `ingest.sources.open_source`)."""
    cfg = config or IngestConfig()
    stages = _Stages(progress)
    cloud = stages.run("fusion", lambda: _cloud(source, cfg, stages.progress))
    if verifier is None:
        verifier = make_verifier(cfg.navigation, embedder)
    # a text verifier loads its model at the first label it judges (seconds of imports). Where
    # the objects can have labels, it loads on a thread while the single-threaded floors,
    # rooms and objects stages run; its errors are raised below. A given embedder is not
    # shared with a thread.
    prefetch = embedder is None and _may_label(cloud, cfg) and hasattr(verifier, "prepare")
    loading = in_background(verifier.prepare, "verifier-load") if prefetch else None
    floors = stages.run("floors", lambda: detect_floors(cloud, cfg.floors))
    layouts = stages.run("rooms", lambda: segment_rooms(cloud, floors, cfg.rooms))
    objects = stages.run("objects", lambda: _objects(cloud, cfg, mask_provider, embedder,
                                                     stages.progress))
    rooms = [r for layout in layouts for r in layout.rooms]
    room_of_object = _room_of_objects(cloud, objects, layouts)
    views = stages.run("semantics", lambda: _room_semantics(cloud, floors, layouts, rooms,
                                                           objects, room_of_object, cfg,
                                                           embedder))
    if loading is not None:
        loading.result()
    nav = stages.run("navigation", lambda: build_navigation(cloud, floors, layouts, objects,
                                                            cfg.navigation, verifier))
    graph = stages.run("graph", lambda: _graph(source, cloud, floors, layouts, objects,
                                               room_of_object, nav, views, cfg, embedder))
    graph.stats.update(_stats(graph, cloud, objects, nav, stages.timings, embedder, verifier,
                              source))
    return IngestResult(graph, cloud, floors, layouts, objects, nav, views, room_of_object,
                        stages.timings, stages.peaks, stages.cpu)


def _may_label(cloud: FusedCloud, cfg: IngestConfig) -> bool:
    """Whether objects can carry labels without an embedder: source labels, oracle setting."""
    return bool(cfg.objects.oracle_labels and cloud.semantic is not None
                and (cloud.semantic > 0).any())


def _cloud(source, cfg: IngestConfig, progress: Progress) -> FusedCloud:
    n = len(source)
    if n > 0:
        cloud = fuse(source.frames(), cfg.fusion,
                     progress=lambda done, name: progress("fusion", done, n, name))
        cloud.label_names = dict(getattr(source, "label_names", None) or
                                 source.meta.get("label_names") or {})
        return cloud
    try:
        pc = source.point_cloud()
    except FailedPrecondition:
        raise FailedPrecondition(f"source {source.path} ({source.format}) has neither frames nor "
                                 "a point cloud; navigation-graph sources are not ingested") from None
    return from_point_cloud(pc, cfg.fusion)


def _objects(cloud: FusedCloud, cfg: IngestConfig, mask_provider, embedder, progress: Progress):
    from ingest.objects import build_objects

    return build_objects(cloud, cfg.objects, mask_provider=mask_provider, embedder=embedder,
                         progress=lambda step, frac: progress("objects", int(frac * 100), 100, step))


def _room_of_objects(cloud: FusedCloud, objects, layouts: list[FloorLayout]
                     ) -> list[tuple[int, int | None]]:
    """(floor index, flat room index or None) of each object, by the majority of its points."""
    offsets = np.cumsum([0] + [len(l.rooms) for l in layouts])
    point_room = np.full(len(cloud), -1, dtype=np.int64)
    point_floor = np.zeros(len(cloud), dtype=np.int64)
    for f, layout in enumerate(layouts):
        k = layout.labels[layout.grid.cells(cloud.xyz[layout.point_idx, :2])]
        point_floor[layout.point_idx] = f
        point_room[layout.point_idx] = np.where(k > 0, offsets[f] + k - 1, -1)
    out = []
    for obj in objects.objects:
        rooms = point_room[obj.points_idx]
        rooms = rooms[rooms >= 0]
        out.append((int(np.bincount(point_floor[obj.points_idx]).argmax()),
                    int(np.bincount(rooms).argmax()) if len(rooms) else None))
    return out


def _room_semantics(cloud, floors, layouts, rooms: list[RoomRegion], objects, room_of_object,
                    cfg: IngestConfig, embedder) -> RoomViews:
    """Visibility weights of the views, VPS room embeddings (image tower), labels and captions."""
    views = assign_views(cloud.views, floors, layouts, cfg.visibility)
    if embedder is not None and getattr(embedder, "has_image_tower", False) and cloud.views:
        feats = embedder.embed_images([v.color for v in cloud.views])
        for j, room in enumerate(rooms):
            mine = np.flatnonzero(views.room_of_view == j)
            if len(mine):
                room.embedding, _ = room_embedding(feats[mine], views.weight[mine], cfg.visibility)
    contents: list[list[str]] = [[] for _ in rooms]
    for obj, (_, r) in zip(objects.objects, room_of_object):
        if r is not None and obj.label:
            contents[r].append(obj.label)
    describe_rooms(rooms, layouts, contents, cfg.rooms.vocabulary, embedder)
    return views


def _graph(source, cloud: FusedCloud, floors, layouts, objects, room_of_object,
           navs: list[FloorNavigation], views: RoomViews, cfg: IngestConfig, embedder) -> m.SceneGraph:
    """Assemble the SceneGraph: one building, then floors, rooms, objects, nav nodes numbered
    consecutively (ids unique across layers), and the edges, frames, floor maps, embeddings."""
    ids = iter(range(1, 1 << 62))
    building = m.Building(next(ids), name=str(getattr(source, "path", "")))
    floor_ids = [next(ids) for _ in floors]
    rooms = [r for layout in layouts for r in layout.rooms]
    room_ids = [next(ids) for _ in rooms]
    object_ids = [next(ids) for _ in objects.objects]
    g = m.SceneGraph(buildings=[building], source=str(getattr(source, "format", "client")),
                     params=cfg.to_dict())
    g.floors = [m.Floor(fid, building.id, fl.level, fl.z_floor, fl.z_ceiling, name=f"floor {fl.level}")
                for fid, fl in zip(floor_ids, floors)]
    g.rooms = [m.Room(rid, floor_ids[r.floor], r.polygon, label=r.label, caption=r.caption,
                      centroid=r.centroid, area=r.area, z_min=floors[r.floor].z_floor,
                      z_max=floors[r.floor].z_ceiling) for rid, r in zip(room_ids, rooms)]
    verdict = _verdicts(navs)
    for k, (obj, oid, (f, r)) in enumerate(zip(objects.objects, object_ids, room_of_object)):
        movable, score, how = verdict.get(k, (False, None, None))
        g.objects.append(m.Object(
            oid, room_ids[r] if r is not None else None, floor_ids[f], _floats(obj.centroid),
            _floats(obj.bbox_min), _floats(obj.bbox_max), label=obj.label, caption=obj.caption,
            n_points=int(obj.n_points), color=_floats(np.asarray(obj.color) / 255.0),
            movable=movable, movability_score=score, movability_source=how,
            interaction_cost=_cost(obj.label) if movable else None))
    local_to_id = _navnodes(g, navs, layouts, floor_ids, room_ids, object_ids, ids)
    for nav in navs:
        for a, b, length, kind in zip(nav.graph.edge_src, nav.graph.edge_dst, nav.graph.edge_length,
                                      nav.graph.edge_kind):
            g.edges.append(m.Edge(local_to_id[int(a)], local_to_id[int(b)], str(kind), float(length)))
    for a, b in stairs_links(cloud, floors, navs):
        pa_, pb = _xyz_of(navs, a), _xyz_of(navs, b)
        g.edges.append(m.Edge(local_to_id[a], local_to_id[b], "stairs", float(np.linalg.norm(pa_ - pb))))
    g.edges += [m.Edge(room_ids[i], room_ids[j], "adjacent") for i, j in _adjacent_rooms(layouts)]
    g.frames = [m.FrameRecord(next(ids), v.pose, v.intrinsics, v.width, v.height,
                              room_id=room_ids[views.room_of_view[i]] if views.room_of_view[i] >= 0 else None,
                              visibility_weight=float(views.weight[i]))
                for i, v in enumerate(cloud.views)]
    g.floor_maps = [m.FloorMap(floor_ids[nav.floor], layouts[nav.floor].grid.resolution,
                               layouts[nav.floor].grid.origin, nav.area.occupancy, nav.area.navigable,
                               nav.area.static)
                    for nav in navs]
    g.points = _point_sets(cloud, layouts, rooms, objects.objects, floor_ids, room_ids,
                           object_ids, cfg)
    g.embeddings = _embeddings(rooms, room_ids, objects.objects, object_ids, g, embedder)
    return g


def _point_sets(cloud: FusedCloud, layouts: list[FloorLayout], rooms: list[RoomRegion], objs,
                floor_ids, room_ids, object_ids, cfg: IngestConfig) -> list[m.PointSet]:
    floor_of_point = np.zeros(len(cloud), dtype=np.int64)
    for f, layout in enumerate(layouts):
        floor_of_point[layout.point_idx] = f
    owner = owners(floor_of_point, [r.point_idx for r in rooms], [o.points_idx for o in objs],
                   floor_ids, room_ids, object_ids)
    return point_sets(cloud.xyz, cloud.rgb, owner, cfg.geometry.voxel_size)


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v, dtype=np.float64).reshape(-1)]


def _cost(label: str | None) -> float:
    from planner.costs import interaction_cost

    return interaction_cost(label or "")


def _verdicts(navs: list[FloorNavigation]) -> dict[int, tuple[bool, float | None, str]]:
    """Object index -> (movable: has an interactive node, P(movable) or None where the efficiency
    filter dropped it, source) for every candidate considered."""
    out = {}
    for nav in navs:
        if nav.update is None:
            continue
        for i, k in enumerate(nav.candidates):
            p = float(nav.update.probability[i])
            out[k] = (bool(nav.update.passable[i]), None if np.isnan(p) else p, nav.verifier)
    return out


def _navnodes(g: m.SceneGraph, navs, layouts, floor_ids, room_ids, object_ids, ids) -> dict[int, int]:
    offsets = np.cumsum([0] + [len(l.rooms) for l in layouts])
    local_to_id = {}
    for nav in navs:
        layout, ng = layouts[nav.floor], nav.graph
        k = layout.labels[layout.grid.cells(ng.xyz[:, :2])] if len(ng) else np.zeros(0, int)
        for i in range(len(ng)):
            nid = next(ids)
            local_to_id[int(ng.ids[i])] = nid
            obj = int(ng.object_id[i])
            g.navnodes.append(m.NavNode(
                nid, floor_ids[nav.floor], float(ng.xyz[i, 0]), float(ng.xyz[i, 1]), float(ng.xyz[i, 2]),
                kind=str(ng.kind[i]), room_id=room_ids[offsets[nav.floor] + k[i] - 1] if k[i] > 0 else None,
                object_id=object_ids[obj] if obj >= 0 else None,
                clearance=None if np.isnan(ng.clearance[i]) else float(ng.clearance[i])))
    return local_to_id


def _xyz_of(navs: list[FloorNavigation], local_id: int) -> np.ndarray:
    for nav in navs:
        hit = np.flatnonzero(nav.graph.ids == local_id)
        if len(hit):
            return nav.graph.xyz[hit[0]]
    raise KeyError(local_id)


def _adjacent_rooms(layouts: list[FloorLayout]) -> list[tuple[int, int]]:
    """Flat room index pairs whose regions touch (4-neighbouring cells with different rooms)."""
    pairs, offset = set(), 0
    for layout in layouts:
        lab = layout.labels
        for a, b in ((lab[:, :-1], lab[:, 1:]), (lab[:-1, :], lab[1:, :])):
            touch = (a != b) & (a > 0) & (b > 0)
            for i, j in set(zip(a[touch].tolist(), b[touch].tolist())):
                pairs.add((offset + min(i, j) - 1, offset + max(i, j) - 1))
        offset += len(layout.rooms)
    return sorted(pairs)


def _embeddings(rooms, room_ids, objs, object_ids, g: m.SceneGraph, embedder) -> list[m.EmbeddingSet]:
    """Image-tower embedder: VPS room vectors and the object stage's view embeddings. Text-only
    embedder: vectors of the node captions/labels (stats say which)."""
    if embedder is None:
        return []
    if getattr(embedder, "has_image_tower", False):
        pairs = [(rid, r.embedding) for rid, r in zip(room_ids, rooms) if r.embedding is not None]
        pairs += [(oid, o.embedding) for oid, o in zip(object_ids, objs) if o.embedding is not None]
        if not pairs:
            return []
        return [m.EmbeddingSet(embedder.model_id, np.array([p[0] for p in pairs], np.int64),
                               np.stack([p[1] for p in pairs]).astype(np.float32))]
    texts = [(r.id, r.caption or r.label) for r in g.rooms] + [(o.id, o.caption or o.label) for o in g.objects]
    texts = [(i, t) for i, t in texts if t]
    if not texts:
        return []
    return [m.EmbeddingSet(embedder.model_id, np.array([i for i, _ in texts], np.int64),
                           embedder.embed_text([t for _, t in texts]))]


def _stats(g: m.SceneGraph, cloud: FusedCloud, objects, navs: list[FloorNavigation], timings,
           embedder, verifier, source) -> dict[str, Any]:
    interactive = sum(n.kind == "interactive" for n in g.navnodes)
    skipped = getattr(source, "skipped", []) or []
    return {
        "counts": {"buildings": len(g.buildings), "floors": len(g.floors), "rooms": len(g.rooms),
                   "objects": len(g.objects), "navnodes": len(g.navnodes),
                   "interactive_nodes": interactive, "edges": len(g.edges), "frames": len(g.frames),
                   "points": len(cloud)},
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "embedder": getattr(embedder, "model_id", None),
        "embeddings_from": (None if embedder is None else "images (visibility-purified views, object crops)"
                            if getattr(embedder, "has_image_tower", False) else "captions and labels (text)"),
        "mask_provider": objects.stats.get("mask_provider"),
        "object_affinity": objects.stats.get("affinity"),
        "verifier": getattr(verifier, "name", None),
        "verifier_calls": sum(n.update.verifier_calls for n in navs if n.update is not None),
        "candidates": sum(len(n.candidates) for n in navs),
        "oracle_labels": bool(objects.stats.get("oracle_labels")),
        "skipped_frames": [{"name": s.name, "reason": s.reason} for s in skipped],
        "source_frames": len(cloud.camera_positions),
    }
