"""One committed version of one scene: its tables, its nav graph, search, grounding, paths."""
from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import pyarrow as pa

from herodb.errors import FailedPrecondition, InvalidArgument, NotFound
from herodb.model import (POINT_LAYERS, SEARCH_LAYERS, Building, Edge, EmbeddingSet, Floor,
                          FloorMap, FrameRecord, NavNode, Object, PointSet, Room, SceneGraph)
from herodb.schema import TABLES

if TYPE_CHECKING:
    from herodb.store import Database


class Scene:
    def __init__(self, db: "Database", scene_id: int, name: str, version: int, *,
                 source: str | None, params: dict, stats: dict, embeddings: list[dict]) -> None:
        self.db, self.scene_id, self.name, self.version = db, scene_id, name, version
        self.source, self.params, self.stats = source, params, stats
        self.embeddings = embeddings      # [{model_id, dim, rows}] in the order written

    def __repr__(self) -> str:
        return f"Scene({self.name!r}, version={self.version})"

    # -- tables -----------------------------------------------------------------------------
    def table(self, name: str) -> pa.Table:
        """Rows of one store table for this version, without the scene/version keys."""
        if name not in TABLES:
            raise InvalidArgument(f"unknown table {name!r}; tables: {', '.join(TABLES)}",
                                  field="table")
        return self.db.cursor().sql(
            f"SELECT * EXCLUDE (scene_id, from_version, to_version) FROM store.{name}_rows "
            "WHERE scene_id = ? AND from_version <= ? AND to_version > ?",
            params=[self.scene_id, self.version, self.version]).to_arrow_table()

    def counts(self) -> dict[str, int]:
        """Rows per store table in this version, counted once (a version never changes)."""
        return self.db.derived.get(self.scene_id, self.version, "counts", self._count_rows)

    def _count_rows(self) -> dict[str, int]:
        cur = self.db.cursor()
        return {t: cur.execute(f"SELECT count(*) FROM store.{t}_rows WHERE scene_id = ? AND "
                               "from_version <= ? AND to_version > ?",
                               [self.scene_id, self.version, self.version]).fetchall()[0][0]
                for t in TABLES}

    def graph(self) -> SceneGraph:
        """The whole version as plain data (what `write_scene` would take to recreate it)."""
        g = graph_from_tables({t: self.table(t) for t in TABLES}, source=self.source,
                              params=self.params, stats=self.stats)
        g.embeddings = [self.embedding_set(s["model_id"]) for s in self.embeddings]
        return g

    def embedding_set(self, model_id: str) -> EmbeddingSet:
        t = self.db.vectors.rows(model_id, scene_id=self.scene_id, version=self.version)
        dim = t.schema.field("vector").type.list_size
        vec = t.column("vector").combine_chunks().flatten().to_numpy(zero_copy_only=False)
        return EmbeddingSet(model_id, np.asarray(t.column("node_id").to_pylist(), np.int64),
                            np.asarray(vec, np.float32).reshape(len(t), dim).copy())

    def floor_map(self, floor_id: int) -> FloorMap:
        rows = self.db.cursor().sql(
            "SELECT * FROM store.floor_maps_rows WHERE scene_id = ? AND from_version <= ? AND "
            "to_version > ? AND floor_id = ?",
            params=[self.scene_id, self.version, self.version, int(floor_id)]).to_arrow_table().to_pylist()
        if not rows:
            raise NotFound(f"scene {self.name!r} v{self.version} has no floor map for floor "
                           f"{floor_id}")
        return _floor_map(rows[0])

    @functools.cached_property
    def _point_sets(self) -> dict[str, dict[int, PointSet]]:
        sets: dict[str, dict[int, PointSet]] = {layer: {} for layer in POINT_LAYERS}
        for r in self.table("points").to_pylist():
            sets[r["layer"]][int(r["node_id"])] = _point_set(r)
        return sets

    def points(self, layer: str, node_id: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Stored points (N x 3 float32 xyz, N x 3 uint8 rgb) of one node of `layer` (object,
        room: its structure without its objects, floor: what lies in no room), or of all nodes
        of that layer. A node without stored points gives empty arrays."""
        if layer not in POINT_LAYERS:
            raise InvalidArgument(f"unknown point layer {layer!r}; layers: "
                                  f"{', '.join(POINT_LAYERS)}", field="layer")
        sets = self._point_sets[layer]
        if node_id is not None:
            chosen = [sets[int(node_id)]] if int(node_id) in sets else []
            if not chosen and int(node_id) not in self._layer_ids(layer):
                raise NotFound(f"scene {self.name!r} v{self.version} has no {layer} {node_id}")
        else:
            chosen = list(sets.values())
        if not chosen:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8)
        return (np.concatenate([p.xyz for p in chosen]),
                np.concatenate([p.rgb for p in chosen]))

    def _layer_ids(self, layer: str) -> set[int]:
        table, idc = {"object": ("objects", "object_id"), "room": ("rooms", "room_id"),
                      "floor": ("floors", "floor_id")}[layer]
        return set(self.table(table).column(idc).to_pylist())

    # -- embedding spaces -------------------------------------------------------------------
    def space(self, model_id: str | None = None) -> dict:
        """The named embedding space of this version, or its default (the first written)."""
        if not self.embeddings:
            raise FailedPrecondition(f"scene {self.name!r} v{self.version} has no embeddings")
        if model_id is None:
            return self.embeddings[0]
        for s in self.embeddings:
            if s["model_id"] == model_id:
                return s
        raise FailedPrecondition(
            f"scene {self.name!r} v{self.version} has no vectors in space {model_id!r}; its "
            f"spaces: {', '.join(s['model_id'] for s in self.embeddings)}")

    def embed_text(self, text: str, space: str | None = None) -> np.ndarray:
        s = self.space(space)
        if s["model_id"].startswith("precomputed:"):
            raise FailedPrecondition(
                f"space {s['model_id']!r} holds client-supplied vectors; HeroDB cannot embed "
                "text into it: pass a query vector, or use text (full-text) search")
        from herodb.embed import load_embedder
        return embed_cached(load_embedder(s["model_id"]), text)

    # -- search -----------------------------------------------------------------------------
    def search(self, text: str | None = None, vector: Sequence[float] | None = None, *,
               layer: str | None = None, k: int = 10, floor_id: int | None = None,
               room_id: int | None = None, node_ids: Sequence[int] | None = None,
               space: str | None = None, mode: str = "vector") -> pa.Table:
        """Top-k nodes by similarity to a text or a vector. mode: vector (embed the text in
        the space), text (full-text over labels and captions) or hybrid (both, fused)."""
        if layer is not None and layer not in SEARCH_LAYERS:
            raise InvalidArgument(f"unknown layer {layer!r}; layers: {', '.join(SEARCH_LAYERS)}",
                                  field="layer")
        if not 1 <= int(k) <= 10_000:
            raise InvalidArgument("k must be between 1 and 10000", field="k")
        if mode not in ("vector", "text", "hybrid"):
            raise InvalidArgument("mode must be vector, text or hybrid", field="mode")
        s = self.space(space)
        filters = dict(scene_id=self.scene_id, version=self.version, k=int(k), layer=layer,
                       floor_id=floor_id, room_id=room_id,
                       node_ids=None if node_ids is None else [int(i) for i in node_ids])
        if mode == "text":
            if not text:
                raise InvalidArgument("text search needs a text", field="text")
            return self.db.vectors.text_search(s["model_id"], text, **filters)
        if vector is None:
            if not text:
                raise InvalidArgument("give a text or a vector", field="text")
            vector = self.embed_text(text, s["model_id"])
        vector = np.asarray(vector, dtype=np.float32).reshape(-1)
        if vector.size != s["dim"]:
            raise InvalidArgument(f"query vector has {vector.size} dimensions; space "
                                  f"{s['model_id']!r} has {s['dim']}", field="vector")
        if not np.isfinite(vector).all() or np.linalg.norm(vector) == 0:
            raise InvalidArgument("query vector must be finite and non-zero", field="vector")
        if mode == "hybrid":
            if not text:
                raise InvalidArgument("hybrid search needs a text", field="text")
            return self.db.vectors.hybrid_search(s["model_id"], vector, text, **filters)
        matrix = self.db.derived.get(self.scene_id, self.version, ("matrix", s["model_id"]),
                                     lambda: self.db.vectors.version_matrix(
                                         s["model_id"], scene_id=self.scene_id,
                                         version=self.version))
        if matrix is not None:
            del filters["scene_id"], filters["version"]
            return matrix.search(vector, **filters)
        return self.db.vectors.search(s["model_id"], vector, **filters)

    def similarity(self, text: str, node_ids: Sequence[int], space: str | None = None
                   ) -> dict[int, float]:
        """Cosine similarity of each node in `node_ids` (that has a vector) to `text`."""
        if not len(node_ids):
            return {}
        hits = self.search(text, node_ids=node_ids, k=min(len(node_ids), 10_000), space=space)
        return dict(zip(hits.column("node_id").to_pylist(), hits.column("score").to_pylist()))

    def ground(self, text: str, *, k_rooms: int = 3, k_objects: int = 5,
               space: str | None = None):
        from herodb.grounding import ground
        return ground(self, text, k_rooms=k_rooms, k_objects=k_objects, space=space)

    # -- updates ----------------------------------------------------------------------------
    def report_interaction(self, object_id: int, succeeded: bool,
                           new_centroid: Sequence[float] | None = None, *,
                           expected_version: int | None = None) -> int:
        """What a robot found when it pushed `object_id`: a failed push makes it impassable
        (movable false, source `interaction`), a successful one marks it movable (verified by
        interaction) and moves it to `new_centroid` if given. Commits a new version of the
        scene on top of its current one and returns it."""
        if not isinstance(succeeded, bool):
            raise InvalidArgument(f"expected true or false, got {succeeded!r}", field="succeeded")
        ops: list[dict] = []
        if new_centroid is not None:
            if not succeeded:
                raise InvalidArgument("a failed push does not move the object",
                                      field="new_centroid")
            ops.append({"op": "move_object", "object_id": object_id,
                        "centroid": list(new_centroid)})
        ops.append({"op": "set_movable", "object_id": object_id, "movable": succeeded,
                    "score": 1.0 if succeeded else 0.0, "source": "interaction"})
        return self.db.update(self.name, ops, expected_version=expected_version)

    # -- paths ------------------------------------------------------------------------------
    def nav_graph(self):
        """The planner's NavGraph of this version (built once per database handle, shared by
        every Scene object of the version)."""
        from herodb.navigation import load_nav_graph
        return self.db.derived.get(self.scene_id, self.version, "nav_graph",
                                   lambda: load_nav_graph(self))

    def plan_path(self, start: Any, goal: Any, interactive: bool = True, refine: bool = False,
                  **options):
        """Interaction-aware shortest path; start/goal: node id, (x, y, z) point, or a text
        (grounded to its best object)."""
        from herodb.navigation import plan_path
        return plan_path(self, start, goal, interactive=interactive, refine=refine, **options)


@functools.lru_cache(maxsize=4096)
def embed_cached(embedder, text: str) -> np.ndarray:
    """The embedding of `text` by `embedder` (read-only; repeated texts, such as a robot's
    standing instructions, are embedded once per process and embedder; texts missed by
    several threads at once are embedded in one batch, see `herodb.embed.batch`)."""
    from herodb.embed.batch import batcher_of
    vec = batcher_of(embedder).embed(text)     # concurrent misses share one model call
    vec.flags.writeable = False
    return vec


def graph_from_tables(tables: dict[str, pa.Table], *, source: str | None, params: dict,
                      stats: dict) -> SceneGraph:
    """Plain data from store-shaped tables (derived `contains` edges dropped)."""
    rows = {t: tables[t].to_pylist() for t in TABLES}
    return SceneGraph(
        buildings=[Building(r["building_id"], r["name"]) for r in rows["buildings"]],
        floors=[Floor(r["floor_id"], r["building_id"], r["level"], r["z_floor"],
                      r["z_ceiling"], r["name"]) for r in rows["floors"]],
        rooms=[Room(r.pop("room_id"), **r) for r in rows["rooms"]],
        objects=[Object(r.pop("object_id"), **r) for r in rows["objects"]],
        navnodes=[NavNode(r.pop("navnode_id"), **r) for r in rows["navnodes"]],
        edges=[Edge(**r) for r in rows["edges"] if r["kind"] != "contains"],
        frames=[FrameRecord(r["frame_id"], np.array(r["pose"]).reshape(4, 4),
                            np.array(r["intrinsics"]).reshape(3, 3), r["width"], r["height"],
                            r["timestamp"], r["room_id"], r["visibility_weight"])
                for r in rows["frames"]],
        floor_maps=[_floor_map(r) for r in rows["floor_maps"]],
        points=[_point_set(r) for r in rows["points"]],
        source=source or "client", params=params, stats=stats)


def _floor_map(r: dict) -> FloorMap:
    shape = (r["height"], r["width"])
    static = r.get("static")           # absent or null: written before schema 4
    return FloorMap(r["floor_id"], r["resolution"], (r["origin_x"], r["origin_y"]),
                    np.frombuffer(r["occupancy"], np.uint8).reshape(shape).copy(),
                    np.frombuffer(r["navigable"], np.uint8).reshape(shape).astype(bool),
                    None if static is None else
                    np.frombuffer(static, np.uint8).reshape(shape).astype(bool))


def _point_set(r: dict) -> PointSet:
    n = int(r["n_points"])
    return PointSet(r["node_id"], np.frombuffer(r["xyz"], "<f4").reshape(n, 3).copy(),
                    np.frombuffer(r["rgb"], np.uint8).reshape(n, 3).copy())
