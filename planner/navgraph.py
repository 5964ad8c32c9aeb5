"""Navigation graph: waypoints (free) and movable obstacles (interactive) joined by undirected
weighted edges.

A NavGraph is a value: its arrays are not changed after construction, and every method that
edits (`add_edges`, `join_floors`, `merge`, `with_nodes`) returns a new graph. The search
structures `plan` needs (CSR adjacency, id -> index map) are built once per graph and cached.

Node arrays (length N, one row per node, ordered as given):
  ids int64 (unique), xyz float64 N x 3, floor int64, kind 'free'|'interactive',
  object_id int64 (-1 none), object_label str ('' none),
  interaction_cost float64 (NaN: use the category default of `planner.costs`),
  movability float64 (the verifier's P(movable) of an interactive node's obstacle, 0..1; NaN:
    certain, i.e. 1; the planner divides the interaction cost by it),
  clearance float64 (metres to the nearest obstacle; NaN unknown).
Edge arrays (length E, each undirected edge once):
  edge_src, edge_dst int64 node ids, edge_length float64 metres, edge_kind 'nav'|'stairs'|'interacts'.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from .errors import PlannerInputError

NODE_KINDS = ("free", "interactive")
EDGE_KINDS = ("nav", "stairs", "interacts")


def _vector(name: str, value: Any, n: int, dtype: Any, default: Any) -> np.ndarray:
    if value is None:
        return np.full(n, default, dtype=dtype)
    arr = np.asarray(value, dtype=dtype)
    if arr.shape != (n,):
        raise PlannerInputError(name, f"expected shape ({n},), got {arr.shape}")
    return arr.copy()


def _strings(name: str, value: Any, n: int, default: str, allowed: tuple[str, ...] | None) -> np.ndarray:
    arr = np.full(n, default, dtype=object) if value is None else np.asarray(value, dtype=object).copy()
    if arr.shape != (n,):
        raise PlannerInputError(name, f"expected shape ({n},), got {arr.shape}")
    if allowed is not None and n:
        bad = ~np.isin(arr.astype(str), allowed)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise PlannerInputError(name, f"position {i}: {arr[i]!r} is not one of {allowed}")
    return arr


@dataclass(eq=False, repr=False)
class NavGraph:
    ids: np.ndarray
    xyz: np.ndarray
    floor: np.ndarray
    kind: np.ndarray
    object_id: np.ndarray
    object_label: np.ndarray
    interaction_cost: np.ndarray
    clearance: np.ndarray
    movability: np.ndarray
    edge_src: np.ndarray
    edge_dst: np.ndarray
    edge_length: np.ndarray
    edge_kind: np.ndarray
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(cls, ids: Any, xyz: Any, floor: Any, edges: Any, *, lengths: Any = None,
                    edge_kind: Any = None, kind: Any = None, object_id: Any = None,
                    object_label: Any = None, interaction_cost: Any = None,
                    clearance: Any = None, movability: Any = None) -> "NavGraph":
        """Validate and build. `edges` is E x 2 node ids; `lengths` default to the 3D distance
        between the ends. A repeated undirected edge keeps its first occurrence."""
        ids_a = np.asarray(ids, dtype=np.int64).reshape(-1)
        n = len(ids_a)
        if len(np.unique(ids_a)) != n:
            dup = ids_a[np.flatnonzero(np.diff(np.sort(ids_a)) == 0)[0]]
            raise PlannerInputError("ids", f"node id {int(dup)} appears more than once")
        xyz_a = np.asarray(xyz, dtype=np.float64)
        if xyz_a.shape != (n, 3):
            raise PlannerInputError("xyz", f"expected shape ({n}, 3), got {xyz_a.shape}")
        if not np.isfinite(xyz_a).all():
            raise PlannerInputError("xyz", f"row {int(np.flatnonzero(~np.isfinite(xyz_a).all(1))[0])} is not finite")
        edges_a = np.asarray(edges, dtype=np.int64)
        if edges_a.size == 0:
            edges_a = edges_a.reshape(0, 2)
        if edges_a.ndim != 2 or edges_a.shape[1] != 2:
            raise PlannerInputError("edges", f"expected shape (E, 2), got {edges_a.shape}")
        order = np.argsort(ids_a, kind="stable")
        pos = np.searchsorted(ids_a, edges_a, sorter=order)
        pos = np.minimum(pos, max(n - 1, 0))
        known = (ids_a[order[pos]] == edges_a) if n else np.zeros(edges_a.shape, bool)
        if not known.all():
            r = int(np.flatnonzero(~known.all(1))[0])
            raise PlannerInputError("edges", f"row {r} names node {edges_a[r].tolist()} not in ids")
        if (edges_a[:, 0] == edges_a[:, 1]).any():
            r = int(np.flatnonzero(edges_a[:, 0] == edges_a[:, 1])[0])
            raise PlannerInputError("edges", f"row {r} is a self loop on node {int(edges_a[r, 0])}")
        move_a = _vector("movability", movability, n, np.float64, np.nan)
        if (move_a < 0).any() or (move_a > 1).any():
            raise PlannerInputError("movability", f"position {int(np.flatnonzero((move_a < 0) | (move_a > 1))[0])} is outside 0..1")
        e = len(edges_a)
        si, di = order[pos[:, 0]], order[pos[:, 1]]
        if lengths is None:
            len_a = np.linalg.norm(xyz_a[si] - xyz_a[di], axis=1)
        else:
            len_a = _vector("lengths", lengths, e, np.float64, 0.0)
            if not (np.isfinite(len_a) & (len_a >= 0)).all():
                raise PlannerInputError("lengths", f"position {int(np.flatnonzero(~(len_a >= 0))[0])} is negative or not finite")
        ekind = _strings("edge_kind", edge_kind, e, "nav", EDGE_KINDS)
        # keep the first of each undirected pair
        key = np.sort(edges_a, axis=1)
        _, first = np.unique(key, axis=0, return_index=True)
        first = np.sort(first)
        return cls(
            ids=ids_a.copy(), xyz=xyz_a.copy(),
            floor=_vector("floor", floor, n, np.int64, 0),
            kind=_strings("kind", kind, n, "free", NODE_KINDS),
            object_id=_vector("object_id", object_id, n, np.int64, -1),
            object_label=_strings("object_label", object_label, n, "", None),
            interaction_cost=_vector("interaction_cost", interaction_cost, n, np.float64, np.nan),
            clearance=_vector("clearance", clearance, n, np.float64, np.nan), movability=move_a,
            edge_src=edges_a[first, 0].copy(), edge_dst=edges_a[first, 1].copy(),
            edge_length=len_a[first], edge_kind=ekind[first])

    @classmethod
    def empty(cls) -> "NavGraph":
        return cls.from_arrays(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, np.int64),
                               np.zeros((0, 2), np.int64))

    def _node_columns(self) -> dict[str, np.ndarray]:
        return dict(ids=self.ids, xyz=self.xyz, floor=self.floor, kind=self.kind,
                    object_id=self.object_id, object_label=self.object_label,
                    interaction_cost=self.interaction_cost, clearance=self.clearance,
                    movability=self.movability)

    def _rebuild(self, nodes: dict[str, np.ndarray], edges: np.ndarray, lengths: np.ndarray,
                 kinds: np.ndarray) -> "NavGraph":
        ids, xyz, floor = nodes.pop("ids"), nodes.pop("xyz"), nodes.pop("floor")
        return NavGraph.from_arrays(ids, xyz, floor, edges, lengths=lengths, edge_kind=kinds, **nodes)

    @property
    def edges(self) -> np.ndarray:
        """E x 2 node ids."""
        return np.stack([self.edge_src, self.edge_dst], axis=1)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def n_edges(self) -> int:
        return len(self.edge_src)

    # ------------------------------------------------------------------ lookups
    def index_of(self, node_ids: Any, argument: str = "node") -> np.ndarray:
        """Row index of each node id; PlannerInputError naming `argument` for an unknown id."""
        if "order" not in self._cache:
            self._cache["order"] = np.argsort(self.ids, kind="stable")
        order = self._cache["order"]
        q = np.asarray(node_ids, dtype=np.int64)
        if len(self) == 0:
            raise PlannerInputError(argument, "the graph has no nodes")
        pos = np.minimum(np.searchsorted(self.ids, q, sorter=order), len(self) - 1)
        idx = order[pos]
        bad = self.ids[idx] != q
        if np.any(bad):
            raise PlannerInputError(argument, f"node id {int(np.atleast_1d(q)[np.atleast_1d(bad)][0])} is not in the graph")
        return idx

    def row(self, node_id: int, argument: str = "node") -> int:
        """Row index of one node id (dict lookup, cached)."""
        rows = self._cache.get("rows")
        if rows is None:
            rows = self._cache["rows"] = {v: i for i, v in enumerate(self.ids.tolist())}
        try:
            return rows[int(node_id)]
        except KeyError:
            raise PlannerInputError(argument, f"node id {int(node_id)} is not in the graph") from None

    def edge_index(self) -> tuple[np.ndarray, np.ndarray]:
        """(src, dst) row indices of the edges."""
        if "edge_index" not in self._cache:
            self._cache["edge_index"] = (self.index_of(self.edge_src), self.index_of(self.edge_dst)) \
                if self.n_edges else (np.zeros(0, np.int64), np.zeros(0, np.int64))
        return self._cache["edge_index"]

    def adjacency(self) -> sparse.csr_matrix:
        """Symmetric N x N CSR of edge lengths (row/col = node row index)."""
        if "adjacency" not in self._cache:
            s, d = self.edge_index()
            n = len(self)
            self._cache["adjacency"] = sparse.csr_matrix(
                (np.concatenate([self.edge_length, self.edge_length]),
                 (np.concatenate([s, d]), np.concatenate([d, s]))), shape=(n, n))
        return self._cache["adjacency"]

    def degree(self) -> np.ndarray:
        s, d = self.edge_index()
        return np.bincount(np.concatenate([s, d]), minlength=len(self))

    def floors(self) -> np.ndarray:
        return np.unique(self.floor)

    def floor_heights(self) -> dict[int, float]:
        """Median node z per floor: what `nearest_node` compares a point's z against."""
        if "floor_heights" not in self._cache:
            self._cache["floor_heights"] = {int(f): float(np.median(self.xyz[self.floor == f, 2]))
                                            for f in self.floors()}
        return self._cache["floor_heights"]

    def floor_of_point(self, point: Any) -> int:
        """The floor whose median node height is nearest to the point's z."""
        heights = self.floor_heights()
        if not heights:
            raise PlannerInputError("point", "the graph has no nodes")
        z = float(np.asarray(point, dtype=float)[2])
        return min(heights, key=lambda f: (abs(heights[f] - z), f))

    # ------------------------------------------------------------------ structure
    def components(self, floor: int | None = None) -> list[np.ndarray]:
        """Connected components as arrays of node ids, largest first. With `floor`, only that
        floor's nodes and the edges between them count."""
        keep = np.ones(len(self), bool) if floor is None else self.floor == floor
        sub = self.adjacency()[keep][:, keep]
        if sub.shape[0] == 0:
            return []
        _, labels = csgraph.connected_components(sub, directed=False)
        ids = self.ids[keep]
        comps = [ids[labels == c] for c in range(labels.max() + 1)]
        return sorted(comps, key=lambda c: (-len(c), int(c.min())))

    def component_labels(self, mask: np.ndarray | None = None) -> np.ndarray:
        """Component label per node over the subgraph of `mask` nodes (-1 outside it)."""
        keep = np.ones(len(self), bool) if mask is None else mask
        labels = np.full(len(self), -1, np.int64)
        if keep.any():
            _, lab = csgraph.connected_components(self.adjacency()[keep][:, keep], directed=False)
            labels[keep] = lab
        return labels

    def nearest_node(self, point: Any, floor: int | None = None, reachable_only: bool = False,
                     kinds: tuple[str, ...] = ("free",), among: np.ndarray | None = None) -> tuple[int, float]:
        """(node id, horizontal distance) of the node nearest to `point` (x, y, z). `floor`
        defaults to the floor nearest the point's z (`floor_of_point`). `reachable_only` skips
        nodes without edges; `among` (bool per node) restricts further. Raises
        PlannerInputError when no node qualifies."""
        p = np.asarray(point, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise PlannerInputError("point", f"expected a finite (x, y, z), got {point!r}")
        f = self.floor_of_point(p) if floor is None else floor
        cand, xy = self._snap_candidates(f, tuple(kinds), reachable_only)
        if among is not None:
            keep = among[cand]
            cand, xy = cand[keep], xy[keep]
        if not len(cand):
            raise PlannerInputError("point", f"no {'/'.join(kinds)} node on floor {f} to snap {p.tolist()} to")
        d = np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])
        i = int(np.argmin(d))
        return int(self.ids[cand[i]]), float(d[i])

    def _snap_candidates(self, floor: int, kinds: tuple[str, ...], reachable_only: bool
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Rows (ascending) of the nodes `nearest_node` may snap to, and their (x, y): kept per
        (floor, kinds, reachable_only), as every point snapped on the graph asks again."""
        key = ("snap", floor, kinds, reachable_only)
        if key not in self._cache:
            ok = (self.floor == floor) & np.isin(self.kind.astype(str), kinds)
            if reachable_only:
                ok &= self.degree() > 0
            cand = np.flatnonzero(ok)
            self._cache[key] = (cand, self.xyz[cand, :2])
        return self._cache[key]

    # ------------------------------------------------------------------ editing
    def add_edges(self, edges: Any, *, lengths: Any = None, kind: str = "nav") -> "NavGraph":
        """A new graph with these edges (E x 2 node ids) added; lengths default to 3D distance."""
        new = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if lengths is None:
            lengths = np.linalg.norm(self.xyz[self.index_of(new[:, 0], "edges")]
                                     - self.xyz[self.index_of(new[:, 1], "edges")], axis=1)
        return self._rebuild(self._node_columns(), np.concatenate([self.edges, new]),
                             np.concatenate([self.edge_length, np.asarray(lengths, float).reshape(-1)]),
                             np.concatenate([self.edge_kind, np.full(len(new), kind, dtype=object)]))

    def join_floors(self, pairs: Any, *, lengths: Any = None) -> "NavGraph":
        """Join floors by stairs: each row of `pairs` is (node on one floor, node on another);
        lengths default to the 3D distance (the stair run)."""
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        fa, fb = self.floor[self.index_of(pairs[:, 0], "pairs")], self.floor[self.index_of(pairs[:, 1], "pairs")]
        if (fa == fb).any():
            r = int(np.flatnonzero(fa == fb)[0])
            raise PlannerInputError("pairs", f"row {r} joins two nodes of floor {int(fa[r])}")
        return self.add_edges(pairs, lengths=lengths, kind="stairs")

    def join_floors_at(self, stairs: Any) -> "NavGraph":
        """Join floors at stair ends given as points: each row is (x, y, z) of the bottom and
        (x, y, z) of the top (6 numbers); each end snaps to the nearest free node of the floor
        its height picks, and the two nodes are joined by a 'stairs' edge."""
        ends = np.asarray(stairs, dtype=float).reshape(-1, 2, 3)
        pairs = [(self.nearest_node(a, reachable_only=False)[0], self.nearest_node(b, reachable_only=False)[0])
                 for a, b in ends]
        return self.join_floors(pairs)

    def __repr__(self) -> str:
        return (f"NavGraph({len(self)} nodes ({int((self.kind == 'interactive').sum())} interactive), "
                f"{self.n_edges} edges, floors {self.floors().tolist()})")

    def merge(self, other: "NavGraph") -> "NavGraph":
        """Union of two graphs with disjoint node ids (e.g. one per floor)."""
        clash = np.intersect1d(self.ids, other.ids)
        if len(clash):
            raise PlannerInputError("other", f"node id {int(clash[0])} is in both graphs")
        a, b = self._node_columns(), other._node_columns()
        nodes = {k: np.concatenate([a[k], b[k]]) for k in a}
        return self._rebuild(nodes, np.concatenate([self.edges, other.edges]),
                             np.concatenate([self.edge_length, other.edge_length]),
                             np.concatenate([self.edge_kind, other.edge_kind]))

    def subgraph(self, keep: np.ndarray) -> "NavGraph":
        """The nodes where `keep` (bool per node) holds and the edges between them."""
        s, d = self.edge_index()
        ek = keep[s] & keep[d]
        nodes = {k: v[keep] for k, v in self._node_columns().items()}
        return self._rebuild(nodes, self.edges[ek], self.edge_length[ek], self.edge_kind[ek])

    # ------------------------------------------------------------------ networkx
    def to_networkx(self) -> nx.Graph:
        """nx.Graph keyed by node id; node attributes x, y, z, floor, kind, object_id,
        object_label, interaction_cost, clearance, movability; edge attributes length (also `weight`), kind."""
        g = nx.Graph()
        for i, nid in enumerate(self.ids.tolist()):
            x, y, z = self.xyz[i].tolist()
            g.add_node(nid, x=x, y=y, z=z, floor=int(self.floor[i]), kind=str(self.kind[i]),
                       object_id=int(self.object_id[i]), object_label=str(self.object_label[i]),
                       interaction_cost=float(self.interaction_cost[i]), clearance=float(self.clearance[i]),
                       movability=float(self.movability[i]))
        for s, d, length, kind in zip(self.edge_src.tolist(), self.edge_dst.tolist(),
                                      self.edge_length.tolist(), self.edge_kind.tolist()):
            g.add_edge(s, d, length=length, weight=length, kind=kind)
        return g

    @classmethod
    def from_networkx(cls, g: nx.Graph) -> "NavGraph":
        """Inverse of `to_networkx`; nodes need x, y, z (or xyz); other attributes default."""
        nodes = list(g.nodes)
        if any(not isinstance(n, (int, np.integer)) for n in nodes):
            raise PlannerInputError("g", "node keys must be integers")
        data = [g.nodes[n] for n in nodes]

        def col(name: str, default: Any) -> list:
            return [d.get(name, default) for d in data]
        try:
            xyz = [d["xyz"] if "xyz" in d else (d["x"], d["y"], d["z"]) for d in data]
        except KeyError as exc:
            raise PlannerInputError("g", f"a node lacks coordinate {exc}") from None
        edges = [(u, v) for u, v in g.edges]
        edata = [g.edges[e] for e in edges]
        lengths = [d.get("length", d.get("weight")) for d in edata]
        return cls.from_arrays(
            nodes, np.asarray(xyz, float).reshape(-1, 3), col("floor", 0),
            np.asarray(edges, np.int64).reshape(-1, 2),
            lengths=None if any(x is None for x in lengths) else lengths,
            edge_kind=[d.get("kind", "nav") for d in edata], kind=col("kind", "free"),
            object_id=col("object_id", -1), object_label=col("object_label", ""),
            interaction_cost=col("interaction_cost", np.nan), clearance=col("clearance", np.nan),
            movability=col("movability", np.nan))
