"""A 3D view of a stored scene in the browser, built on viser: floor maps, rooms (coloured
fills, outlines, labels), stored points, object boxes (movable ones red) with labels, the nav
graph with clickable nodes, a search box that highlights hits, and click-to-plan (two clicks on
the floor or on nav nodes: the path is drawn with the obstacles it moves).

It reads everything through a `herodb.Connection`, so the same viewer runs embedded
(`herodb.connect(DIR)`) or against a server (`grpc://HOST:PORT`): the layers through read-only
SQL, the floor maps through GetFloorMap, search through Search, paths through PlanPath. It
follows new versions through the change feed (`Connection.watch`, the WatchScene RPC on a
server: every writer's versions; embedded: the writes made through the same database object,
since DuckDB lets no other process write a directory that this one holds)."""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from herodb.errors import (DeadlineExceeded, FailedPrecondition, HeroDBError, InvalidArgument,
                           NotFound)

if TYPE_CHECKING:
    from herodb.connection import Connection
    from herodb_client import types as t

log = logging.getLogger(__name__)
HIT = (255, 200, 0)
MOVED = (230, 0, 230)
MOVABLE = (220, 30, 30)
FIXED = (150, 110, 70)
PLAN_HINT = "Click two places on the floor (or two nav nodes) to plan a path."
ROOM_COLOURS = ((228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0),
                (166, 86, 40), (247, 129, 191))
ROOM_FILL_OPACITY = 0.3
# floor map cells as drawn (RGBA): unknown is transparent
MAP_FREE, MAP_NAVIGABLE, MAP_OCCUPIED = (238, 238, 238, 255), (214, 234, 214, 255), \
    (120, 120, 120, 255)
MAX_OBJECT_LABELS = 400   # viser sends one message per label: beyond this, boxes only
CORNER_BITS = np.array([[(k >> i) & 1 for i in range(3)] for k in range(8)], bool)
BOX_EDGES = np.array([(a, b) for a in range(8) for b in range(8)
                      if a < b and bin(a ^ b).count("1") == 1])      # the 12 edges of a box
LAYER_TABLES = ("floors", "rooms", "objects", "navnodes", "edges", "points")
RESUME_PAUSE = 1.0        # seconds before the change feed is asked again after it broke off


@dataclass
class SceneData:
    """One committed version as the viewer draws it (read through a Connection)."""

    name: str
    version: int
    floors: list[dict]
    rooms: dict[int, dict]
    objects: dict[int, dict]
    navnodes: list[dict]
    edges: list[dict]
    points: dict[str, tuple[np.ndarray, np.ndarray]]      # layer -> (xyz, rgb)
    floor_maps: dict[int, "t.FloorMap"] = field(default_factory=dict)


def load_scene(connection: "Connection", name: str | None,
               version: int | None = None) -> SceneData:
    """The layers, points and floor maps of `name` (or the only scene) at `version`
    (default: its current one)."""
    infos = connection.scenes()
    if name is None:
        if len(infos) != 1:
            raise InvalidArgument(f"name a scene: the database holds {len(infos)} "
                                  f"({', '.join(sorted(i.name for i in infos)) or 'none'})",
                                  field="scene")
        info = infos[0]
    else:
        found = [i for i in infos if i.name == name]
        if not found:
            raise NotFound(f"no scene named {name!r}")
        info = found[0]
    v = info.current_version if version is None else int(version)
    rows = {t: connection.sql(
        f"SELECT * EXCLUDE (scene_id, from_version, to_version) FROM store.{t}_rows "
        f"WHERE scene_id = {int(info.scene_id)} AND from_version <= {v} AND to_version > {v}"
        ).to_pylist() for t in LAYER_TABLES}
    data = SceneData(info.name, v, rows["floors"], {r["room_id"]: r for r in rows["rooms"]},
                     {o["object_id"]: o for o in rows["objects"]}, rows["navnodes"],
                     rows["edges"], _points(rows["points"]))
    for f in data.floors:
        try:
            data.floor_maps[f["floor_id"]] = connection.get_floor_map(
                info.name, f["floor_id"], version=v)
        except NotFound:              # e.g. an imported scene graph without free space
            pass
    return data


def _points(rows: list[dict]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out: dict[str, tuple[list, list]] = {}
    for r in rows:
        n = int(r["n_points"])
        xyz, rgb = out.setdefault(r["layer"], ([], []))
        xyz.append(np.frombuffer(r["xyz"], "<f4").reshape(n, 3))
        rgb.append(np.frombuffer(r["rgb"], np.uint8).reshape(n, 3))
    return {layer: (np.concatenate(xyz), np.concatenate(rgb)) for layer, (xyz, rgb) in
            out.items()}


class Viewer:
    """Serve `scene` of `connection` on host:port; `stop()` ends it (the caller closes the
    connection, which also ends a change feed still waiting)."""

    def __init__(self, connection: "Connection", scene: str | None = None, *,
                 host: str = "127.0.0.1", port: int = 8080) -> None:
        import viser

        self.connection = connection
        self.data = load_scene(connection, scene)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._lock = threading.RLock()
        self._clicks: list[np.ndarray] = []
        self._stop = threading.Event()
        gui = self.server.gui
        self.status = gui.add_markdown("")
        self.query = gui.add_text("Search", "")
        self.search_button = gui.add_button("Search")
        self.hits = gui.add_markdown("")
        self.path_info = gui.add_markdown(PLAN_HINT)
        self.search_button.on_click(lambda _: self.search(self.query.value))
        self.server.scene.on_pointer_event("click")(self._on_floor_click)
        self.draw()
        self._follower = threading.Thread(target=self._follow, name="herodb-view-follow",
                                          daemon=True)
        self._follower.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def rooms(self) -> dict[int, dict]:
        return self.data.rooms

    @property
    def objects(self) -> dict[int, dict]:
        return self.data.objects

    def stop(self) -> None:
        self._stop.set()
        self.server.stop()

    # -- drawing ----------------------------------------------------------------------------
    def draw(self) -> None:
        """(Re)draw the whole version."""
        with self._lock:
            self._draw()

    def _draw(self) -> None:
        d, sc = self.data, self.server.scene
        sc.reset()
        sc.set_up_direction("+z")
        self.z_floor = min((f["z_floor"] for f in d.floors), default=0.0)
        z_of = {f["floor_id"]: f["z_floor"] for f in d.floors}
        for fid, fmap in d.floor_maps.items():
            self._floor_map(f"/floor_maps/{fid}", fmap, z_of[fid] - 0.03)
        for layer, size in (("floor", 0.03), ("room", 0.03), ("object", 0.035)):
            if layer in d.points:
                xyz, rgb = d.points[layer]
                sc.add_point_cloud(f"/points/{layer}", xyz, rgb, point_size=size,
                                   point_shading="flat")
        for k, r in enumerate(d.rooms.values()):
            colour, z = ROOM_COLOURS[k % len(ROOM_COLOURS)], z_of[r["floor_id"]]
            self._fill(f"/rooms/{r['room_id']}/fill", r, z - 0.015, colour)
            self._outline(f"/rooms/{r['room_id']}/outline", r, z, colour, 0.03)
            cx, cy = r["centroid"][:2]
            sc.add_label(f"/rooms/{r['room_id']}/label", f"{r['label'] or 'room'} #{r['room_id']}",
                         position=(cx, cy, z + 0.1))
        for kind, colour in (("movable", MOVABLE), ("fixed", FIXED)):
            self._wireframes(f"/objects/{kind}", [o for o in d.objects.values()
                                                   if o["movable"] == (kind == "movable")],
                             colour)
        labelled = sorted((o for o in d.objects.values() if o["movable"] or o["label"]),
                          key=lambda o: not o["movable"])[:MAX_OBJECT_LABELS]
        for o in labelled:
            text = f"{o['label'] or 'object'}" + (" (movable)" if o["movable"] else "")
            cx, cy = o["centroid"][:2]      # at floor height: no parallax from above
            sc.add_label(f"/object_labels/{o['object_id']}", text,
                         position=(cx, cy, z_of.get(o["floor_id"], self.z_floor) + 0.05))
        self._nav_graph()
        self._frame_camera()
        self.status.content = (f"**{d.name}** v{d.version}: {len(d.rooms)} rooms, "
                               f"{len(d.objects)} objects")
        self.hits.content = ""                    # hits and paths of an older version are gone
        self.path_info.content = PLAN_HINT
        self._clicks = []

    def _floor_map(self, name: str, fmap: "t.FloorMap", z: float) -> None:
        """The occupancy grid as an image on the floor (free, navigable, occupied; unknown
        cells transparent)."""
        image = np.zeros((fmap.height, fmap.width, 4), np.uint8)
        image[fmap.data == 0] = MAP_FREE
        image[fmap.navigable] = MAP_NAVIGABLE
        image[fmap.data == 100] = MAP_OCCUPIED
        w, h = fmap.width * fmap.resolution, fmap.height * fmap.resolution
        x0, y0 = fmap.origin[:2]
        # grid row 0 is the lowest y, as viser draws an image's row 0 (checked in a browser)
        self.server.scene.add_image(name, image, w, h, format="png",
                                    position=(x0 + w / 2, y0 + h / 2, z), cast_shadow=False,
                                    receive_shadow=False)

    def _fill(self, name: str, room: dict, z: float, colour) -> None:
        import shapely

        poly = shapely.Polygon(room["polygon"])
        if not poly.is_valid:
            poly = shapely.make_valid(poly)
        tris = [np.asarray(g.exterior.coords)[:3] for g in
                shapely.constrained_delaunay_triangles(poly).geoms if g.area > 0]
        if not tris:
            return
        xy = np.concatenate(tris)
        vertices = np.column_stack([xy, np.full(len(xy), z)]).astype(np.float32)
        faces = np.arange(len(xy), dtype=np.uint32).reshape(-1, 3)
        self.server.scene.add_mesh_simple(name, vertices, faces, color=colour,
                                          opacity=ROOM_FILL_OPACITY, side="double",
                                          cast_shadow=False, receive_shadow=False)

    def _outline(self, name: str, room: dict, z: float, colour, thickness: float) -> None:
        poly = np.asarray(room["polygon"], np.float64)
        ring = np.column_stack([poly, np.full(len(poly), z)])
        segs = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
        self.server.scene.add_line_segments(name, segs, colour, thickness=thickness)

    def _wireframes(self, name: str, objects: list[dict], colour) -> None:
        """The objects' boxes as one set of line segments (one scene node, not one each)."""
        if not objects:
            return
        lo = np.array([o["bbox_min"] for o in objects], np.float64)
        hi = np.array([o["bbox_max"] for o in objects], np.float64)
        corners = np.where(CORNER_BITS[None, :, :], hi[:, None, :], lo[:, None, :])
        segs = corners[:, BOX_EDGES].reshape(-1, 2, 3)
        self.server.scene.add_line_segments(name, segs, colour, thickness=0.02)

    def _box(self, name: str, o: dict, colour, opacity: float | None = None) -> None:
        lo, hi = np.asarray(o["bbox_min"]), np.asarray(o["bbox_max"])
        self.server.scene.add_box(name, colour, tuple(np.maximum(hi - lo, 0.01)),
                                  wireframe=opacity is None, opacity=opacity,
                                  position=tuple((lo + hi) / 2))

    def _nav_graph(self) -> None:
        nodes = self.data.navnodes
        if not nodes:
            return
        at = {n["navnode_id"]: np.array([n["x"], n["y"], n["z"]]) for n in nodes}
        edges = [e for e in self.data.edges if e["kind"] in ("nav", "stairs", "interacts")]
        if edges:
            segs = np.stack([[at[e["src"]], at[e["dst"]]] for e in edges])
            self.server.scene.add_line_segments("/nav/edges", segs, (70, 70, 70),
                                                thickness=0.015)
        for n in nodes:
            h = self.server.scene.add_icosphere(
                f"/nav/nodes/{n['navnode_id']}", 0.09 if n["kind"] == "interactive" else 0.06,
                MOVABLE if n["kind"] == "interactive" else (30, 90, 220),
                position=tuple(at[n["navnode_id"]]))
            h.on_click(lambda _, nid=n["navnode_id"]: self._pick(at[nid]))

    def _frame_camera(self) -> None:
        """Look down at the scene from above its centre (new clients and Reset View)."""
        xy = [np.asarray(r["polygon"]) for r in self.rooms.values()]
        xy += [np.array([[n["x"], n["y"]] for n in self.data.navnodes])] \
            if self.data.navnodes else []
        pts = np.concatenate(xy) if xy else np.zeros((1, 2))
        centre = (pts.min(0) + pts.max(0)) / 2
        span = float(np.max(pts.max(0) - pts.min(0))) or 5.0
        cam = self.server.initial_camera
        cam.look_at = (centre[0], centre[1], self.z_floor)
        cam.position = (centre[0], centre[1] - 0.01, self.z_floor + 1.1 * span)
        cam.up = (0.0, 1.0, 0.0)
        for client in self.server.get_clients().values():
            client.camera.look_at = cam.look_at
            client.camera.position = cam.position

    # -- search -----------------------------------------------------------------------------
    def search(self, text: str) -> list[int]:
        """Highlight the rooms and objects that match `text`; returns their ids."""
        with self._lock:
            return self._search(text)

    def _search(self, text: str) -> list[int]:
        sc, d = self.server.scene, self.data
        sc.remove_by_name("/hits")
        text = (text or "").strip()
        if not text:
            self.hits.content = ""
            return []
        try:
            try:
                hits = self.connection.search(d.name, text, k=5, version=d.version)
            except FailedPrecondition:           # no embedder for this space: full text
                hits = self.connection.search(d.name, text, k=5, version=d.version,
                                              mode="text")
        except HeroDBError as exc:
            self.hits.content = f"search failed: {exc}"
            return []
        rows = [h for h in hits if h.layer in ("room", "object")]
        for h in rows:
            if h.layer == "object" and h.node_id in d.objects:
                self._box(f"/hits/{h.node_id}", d.objects[h.node_id], HIT, opacity=1.0)
            elif h.node_id in d.rooms:
                self._outline(f"/hits/{h.node_id}", d.rooms[h.node_id], self.z_floor + 0.02,
                              HIT, 0.08)
        self.hits.content = (f"{len(rows)} hits for *{text}*: " + ", ".join(
            f"{h.label or h.layer} #{h.node_id}" for h in rows)) if rows else \
            f"no hits for *{text}*"
        return [h.node_id for h in rows]

    # -- click to plan ----------------------------------------------------------------------
    def _on_floor_click(self, event) -> None:
        o, d = np.asarray(event.ray_origin), np.asarray(event.ray_direction)
        if abs(d[2]) < 1e-9:
            return
        t = (self.z_floor - o[2]) / d[2]
        if t > 0:
            self._pick(o + t * d)

    def _pick(self, point: np.ndarray) -> None:
        with self._lock:
            self._clicks.append(np.asarray(point, np.float64))
            if len(self._clicks) < 2:
                self.server.scene.add_icosphere("/path/start", 0.12, MOVED,
                                                position=tuple(point))
                self.path_info.content = "start set; click the goal"
                return
            start, goal = self._clicks
            self._clicks = []
        self.plan(start, goal)

    def plan(self, start, goal) -> "t.PathResult | None":
        """Plan an interactive path and draw it with the obstacles it moves."""
        with self._lock:
            return self._plan(start, goal)

    def _plan(self, start, goal) -> "t.PathResult | None":
        sc, d = self.server.scene, self.data
        sc.remove_by_name("/path")
        try:
            result = self.connection.plan_path(d.name, tuple(map(float, start)),
                                               tuple(map(float, goal)), interactive=True,
                                               version=d.version)
        except HeroDBError as exc:
            self.path_info.content = f"no path: {exc}"
            return None
        if not result.reachable:
            self.path_info.content = f"goal unreachable: {result.message}"
            return result
        pts = np.asarray(result.waypoints, np.float64) + [0, 0, 0.05]
        if len(pts) > 1:
            sc.add_line_segments("/path/line", np.stack([pts[:-1], pts[1:]], axis=1), MOVED,
                                 thickness=0.06)
        for i in result.interactions:
            if i.object_id in d.objects:
                self._box(f"/path/moved/{i.object_id}", d.objects[i.object_id], MOVED, 0.7)
        moved = ", ".join(f"{i.label} #{i.object_id}" for i in result.interactions) or "nothing"
        self.path_info.content = f"path {result.length:.2f} m, moves {moved}"
        return result

    # -- live -------------------------------------------------------------------------------
    def _follow(self) -> None:
        """Redraw each new version the change feed announces; when the feed breaks off (a
        deadline, a restarting server), ask again from the last version shown."""
        while not self._stop.is_set():
            try:
                for change in self.connection.watch(self.data.name, self.data.version):
                    if self._stop.is_set():
                        return
                    if change.version > self.data.version:
                        self._show(change.version)
            except DeadlineExceeded:     # a remote feed lasts the client's deadline: resume
                continue
            except Exception as exc:  # noqa: BLE001 - keep following; report, then resume
                if self._stop.is_set():
                    return
                log.warning("following scene %s: %s", self.data.name, exc)
            self._stop.wait(RESUME_PAUSE)

    def _show(self, version: int) -> None:
        data = load_scene(self.connection, self.data.name, version)
        with self._lock:
            self.data = data
            self._draw()

