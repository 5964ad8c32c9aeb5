"""What HQL can name: labels with their properties (mapped onto store columns), relationship
types with the edges behind them, and procedures. Everything the compiler writes into SQL as
an identifier comes from these tables, never from the query text."""
from __future__ import annotations

from dataclasses import dataclass

# property types: int, float, string, bool, list
_NUM = "float"


@dataclass(frozen=True)
class Label:
    name: str
    table: str                     # store.<table>
    props: dict[str, tuple[str, str]]   # property -> (column, type)
    position: tuple[str, ...] | None    # property (list) or (x, y, z) properties; None: none


LABELS: dict[str, Label] = {l.name: l for l in (
    Label("Building", "buildings", {"id": ("building_id", "int"), "name": ("name", "string")},
          None),
    Label("Floor", "floors", {
        "id": ("floor_id", "int"), "building_id": ("building_id", "int"),
        "level": ("level", "int"), "z_floor": ("z_floor", _NUM),
        "z_ceiling": ("z_ceiling", _NUM), "name": ("name", "string")}, None),
    Label("Room", "rooms", {
        "id": ("room_id", "int"), "label": ("label", "string"), "floor_id": ("floor_id", "int"),
        "caption": ("caption", "string"), "area": ("area", _NUM),
        "centroid": ("centroid", "list"), "polygon": ("polygon", "list"),
        "z_min": ("z_min", _NUM), "z_max": ("z_max", _NUM)}, ("centroid",)),
    Label("Object", "objects", {
        "id": ("object_id", "int"), "label": ("label", "string"), "movable": ("movable", "bool"),
        "room_id": ("room_id", "int"), "floor_id": ("floor_id", "int"),
        "caption": ("caption", "string"), "centroid": ("centroid", "list"),
        "bbox_min": ("bbox_min", "list"), "bbox_max": ("bbox_max", "list"),
        "n_points": ("n_points", "int"), "color": ("color", "list"),
        "movability_score": ("movability_score", _NUM),
        "movability_source": ("movability_source", "string"),
        "interaction_cost": ("interaction_cost", _NUM)}, ("centroid",)),
    Label("NavNode", "navnodes", {
        "id": ("navnode_id", "int"), "x": ("x", _NUM), "y": ("y", _NUM), "z": ("z", _NUM),
        "floor_id": ("floor_id", "int"), "kind": ("kind", "string"),
        "room_id": ("room_id", "int"), "object_id": ("object_id", "int"),
        "clearance": ("clearance", _NUM)}, ("x", "y", "z")),
    # a node whose label the pattern leaves open: the store's `nodes` view over all layers
    Label("Node", "nodes", {
        "id": ("node_id", "int"), "layer": ("layer", "string"), "label": ("label", "string"),
        "floor_id": ("floor_id", "int"), "room_id": ("room_id", "int"),
        "position": ("position", "list")}, ("position",)),
)}
USER_LABELS = [n for n in LABELS if n != "Node"]
LAYER_OF = {"Building": "building", "Floor": "floor", "Room": "room", "Object": "object",
            "NavNode": "navnode"}


@dataclass(frozen=True)
class RelType:
    name: str
    edge_kinds: tuple[str, ...]    # store.edges kinds behind it; () for PASSES
    undirected: bool
    inverse: bool                  # IN: CONTAINS read from child to parent
    ends: tuple[tuple[str, str], ...]   # (tail label, head label) pairs it can join
    props: dict[str, tuple[str, str]]


_EDGE_PROPS = {"kind": ("kind", "string"), "length": ("length", _NUM),
               "cost": ("cost", _NUM), "via_object": ("via_object", "int")}
_HIERARCHY = (("Building", "Floor"), ("Floor", "Room"), ("Room", "Object"))
RELS: dict[str, RelType] = {r.name: r for r in (
    RelType("CONTAINS", ("contains",), False, False, _HIERARCHY, {}),
    RelType("IN", ("contains",), False, True, tuple((b, a) for a, b in _HIERARCHY), {}),
    RelType("NAV", ("nav", "stairs", "interacts"), True, False, (("NavNode", "NavNode"),),
            _EDGE_PROPS),
    RelType("ADJACENT", ("adjacent",), True, False, (("Room", "Room"), ("Object", "Object")),
            _EDGE_PROPS),
    RelType("PASSES", (), False, False, (("NavNode", "Object"),), {}),
)}

MAX_HOPS = 32           # upper bound of an open-ended variable-length relationship

# procedures: name -> (argument names, {column: type})
PROCEDURES: dict[str, tuple[tuple[str, ...], dict[str, str]]] = {
    "ground": (("text", "options"), {
        "object_id": "int", "room_id": "int", "label": "string", "centroid": "list",
        "score": "float", "object_score": "float", "room_label": "string",
        "room_score": "float", "rank": "int"}),
    "path": (("start", "goal", "options"), {
        "reachable": "bool", "length": "float", "cost": "float", "node_ids": "list",
        "waypoints": "list", "interactions": "list", "moved": "list",
        "n_interactions": "int", "start_snap": "float", "goal_snap": "float",
        "message": "string"}),
}
