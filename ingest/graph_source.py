"""Scenes from sources that bring their own navigation graph (Matterport3D connectivity):
no perception, the graph is stored as it is - one building, the source's floor levels, a nav
node per viewpoint (at the camera position, named by the viewpoint id) and a nav edge per
navigable pair, weighted by 3D distance."""
from __future__ import annotations

import numpy as np

from herodb.model import Building, Edge, Floor, NavNode, SceneGraph

GRAPH_FORMATS = ("mp3d-connectivity",)
STOREY = 3.0      # metres; ceiling of the top floor above its level (the source has none)


def is_graph_source(source) -> bool:
    return getattr(source, "format", None) in GRAPH_FORMATS


def scene_from_nav_graph(source) -> SceneGraph:
    data = source.nav_graph()
    levels = list(data.floor_heights) or [float(np.min(data.xyz[:, 2]))]
    g = SceneGraph(source=f"{source.format}:{source.path}", params={"format": source.format},
                   stats={**source.meta, "viewpoints": len(data.ids),
                          "edges": int(len(data.edges)), "floors": len(levels)})
    g.buildings = [Building(1, str(source.meta.get("scan", "")))]
    floor_ids = [2 + i for i in range(len(levels))]
    g.floors = [Floor(fid, 1, i, float(z), float(levels[i + 1] if i + 1 < len(levels)
                                                 else z + STOREY), f"level {i}")
                for i, (fid, z) in enumerate(zip(floor_ids, levels))]
    first = floor_ids[-1] + 1
    g.navnodes = [NavNode(first + i, floor_ids[int(f)], *map(float, p), name=str(name))
                  for i, (name, p, f) in enumerate(zip(data.ids, data.xyz, data.floor))]
    lengths = np.linalg.norm(data.xyz[data.edges[:, 0]] - data.xyz[data.edges[:, 1]], axis=1)
    kinds = ["nav" if data.floor[a] == data.floor[b] else "stairs" for a, b in data.edges]
    g.edges = [Edge(first + int(a), first + int(b), k, float(d))
               for (a, b), k, d in zip(data.edges, kinds, lengths)]
    return g
