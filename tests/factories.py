"""Small hand-made scene graphs for store, query and service tests.

`small_house()` is a one-building, one-floor, two-room house (kitchen and bedroom joined by a
door) with four objects, a nav graph of a corridor through the door and one interactive node
(a carton in the doorway), a floor map and text-embedder-free vectors (a tiny 4-D
"precomputed" space whose axes mean kitchen-ness, bedroom-ness, furniture-ness, box-ness), so
tests can reason about similarity by hand."""
from __future__ import annotations

import numpy as np

from herodb.model import (Building, Edge, EmbeddingSet, Floor, FloorMap, FrameRecord, NavNode,
                          Object, Room, SceneGraph)

SPACE = "precomputed:toy:4"


def _unit(v) -> list[float]:
    v = np.asarray(v, dtype=np.float64)
    return (v / np.linalg.norm(v)).tolist()


def small_house(n_extra_objects: int = 0, seed: int = 0) -> SceneGraph:
    rng = np.random.default_rng(seed)
    g = SceneGraph(source="test:small_house", params={"seed": seed})
    g.buildings = [Building(1, "house")]
    g.floors = [Floor(2, 1, 0, 0.0, 2.7, "ground")]
    g.rooms = [
        Room(10, 2, [[0, 0], [4, 0], [4, 3], [0, 3]], label="kitchen",
             caption="a room with a refrigerator and a table"),
        Room(11, 2, [[4, 0], [8, 0], [8, 3], [4, 3]], label="bedroom",
             caption="a room with a bed"),
    ]
    g.objects = [
        Object(20, 10, 2, [1.0, 2.5, 0.9], [0.6, 2.2, 0.0], [1.4, 2.8, 1.8], "refrigerator",
               n_points=500, movable=False),
        Object(21, 10, 2, [2.0, 1.5, 0.4], [1.5, 1.0, 0.0], [2.5, 2.0, 0.8], "table",
               n_points=300, movable=False),
        Object(22, 11, 2, [6.5, 1.5, 0.3], [5.5, 0.5, 0.0], [7.5, 2.5, 0.6], "bed",
               n_points=800, movable=False),
        Object(23, 10, 2, [3.8, 1.5, 0.25], [3.6, 1.3, 0.0], [4.0, 1.7, 0.5], "carton",
               n_points=80, movable=True, movability_score=0.9, movability_source="prior",
               interaction_cost=2.0),
    ]
    vectors = {10: [1, 0, 0.1, 0], 11: [0, 1, 0.1, 0], 20: [0.8, 0, 1, 0], 21: [0.5, 0, 1, 0],
               22: [0, 0.8, 1, 0], 23: [0.2, 0, 0.2, 1]}
    oid = 100
    for i in range(n_extra_objects):
        c = rng.uniform([0.3, 0.3, 0.1], [7.7, 2.7, 1.0])
        room = 10 if c[0] < 4 else 11
        g.objects.append(Object(oid, room, 2, c.tolist(), (c - 0.1).tolist(),
                                (c + 0.1).tolist(), "chair" if i % 2 else "box", n_points=50,
                                movable=bool(i % 3 == 0)))
        vectors[oid] = rng.normal(size=4).tolist()
        oid += 1
    # corridor y = 1.5 from x = 0.5 to 7.5 every metre; the carton's node sits in the door
    xs = [0.5, 1.5, 2.5, 3.0, 5.0, 5.5, 6.5, 7.5]
    g.navnodes = [NavNode(30 + i, 2, x, 1.5 if x not in (1.5, 2.5) else 0.5, 0.0,
                          room_id=10 if x < 4 else 11, clearance=0.4) for i, x in enumerate(xs)]
    g.navnodes.append(NavNode(50, 2, 4.0, 1.5, 0.0, kind="interactive", room_id=10,
                              object_id=23, clearance=0.3))
    ids = [n.id for n in g.navnodes[:-1]]
    nav = list(zip(ids[:3], ids[1:4])) + list(zip(ids[4:7], ids[5:8]))
    g.edges = [Edge(a, b, "nav") for a, b in nav]
    g.edges += [Edge(33, 50, "interacts", via_object=23), Edge(50, 34, "interacts",
                                                                 via_object=23)]
    g.edges.append(Edge(10, 11, "adjacent"))
    occ = np.zeros((60, 160), np.uint8)
    occ[[0, -1], :] = 1
    occ[:, [0, -1]] = 1
    occ[:, 80] = 1
    occ[25:35, 80] = 0                      # the door
    g.floor_maps = [FloorMap(2, 0.05, (0.0, 0.0), occ, occ == 0)]
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 1.0, 1.5]
    g.frames = [FrameRecord(0, pose, np.array([[500, 0, 320], [0, 500, 240], [0, 0, 1.0]]), 640,
                            480, timestamp=0.0, room_id=10, visibility_weight=0.7)]
    ids_v = sorted(vectors)
    g.embeddings = [EmbeddingSet(SPACE, np.array(ids_v),
                                 np.array([_unit(vectors[i]) for i in ids_v], np.float32))]
    return g
