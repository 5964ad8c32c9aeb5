"""A 3D view of a stored scene in the browser, built on viser: floors and room outlines with
labels, stored points, object boxes (movable ones red) with labels, the nav graph with
clickable nodes, a search box that highlights hits, and click-to-plan (two clicks on the floor
or on nav nodes: the path is drawn with the obstacles it moves). It follows new versions by
polling the scene's current version."""
from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING

import numpy as np

from herodb.errors import FailedPrecondition, HeroDBError

if TYPE_CHECKING:
    from herodb.scene import Scene
    from herodb.store import Database

log = logging.getLogger(__name__)
HIT = (255, 200, 0)
MOVED = (230, 0, 230)
MOVABLE = (220, 30, 30)
FIXED = (150, 110, 70)
PLAN_HINT = "Click two places on the floor (or two nav nodes) to plan a path."
ROOM_COLOURS = ((228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0),
                (166, 86, 40), (247, 129, 191))


class Viewer:
    def __init__(self, db: "Database", scene: str | None = None, *, host: str = "127.0.0.1",
                 port: int = 8080, poll: float = 1.0) -> None:
        import viser

        self.db, self.poll = db, poll
        self.scene: Scene = db.scene(scene)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._lock = threading.Lock()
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
        threading.Thread(target=self._follow, name="herodb-view-poll", daemon=True).start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    def stop(self) -> None:
        self._stop.set()
        self.server.stop()

    # -- drawing ----------------------------------------------------------------------------
    def draw(self) -> None:
        """(Re)draw the whole version."""
        s, sc = self.scene, self.server.scene
        sc.reset()
        sc.set_up_direction("+z")
        floors = s.table("floors").to_pylist()
        self.z_floor = min((f["z_floor"] for f in floors), default=0.0)
        self.objects = {o["object_id"]: o for o in s.table("objects").to_pylist()}
        self.rooms = {r["room_id"]: r for r in s.table("rooms").to_pylist()}
        z_of = {f["floor_id"]: f["z_floor"] for f in floors}
        for layer, size in (("floor", 0.03), ("room", 0.03), ("object", 0.035)):
            xyz, rgb = s.points(layer)
            if len(xyz):
                sc.add_point_cloud(f"/points/{layer}", xyz, rgb, point_size=size,
                                   point_shading="flat")
        for k, r in enumerate(self.rooms.values()):
            self._outline(f"/rooms/{r['room_id']}", r, z_of[r["floor_id"]],
                          ROOM_COLOURS[k % len(ROOM_COLOURS)], 0.03)
            cx, cy = r["centroid"][:2]
            sc.add_label(f"/rooms/{r['room_id']}/label", f"{r['label'] or 'room'} #{r['room_id']}",
                         position=(cx, cy, z_of[r["floor_id"]] + 0.1))
        for o in self.objects.values():
            self._box(f"/objects/{o['object_id']}", o, MOVABLE if o["movable"] else FIXED)
            if o["movable"] or o["label"]:
                text = f"{o['label'] or 'object'}" + (" (movable)" if o["movable"] else "")
                cx, cy = o["centroid"][:2]      # at floor height: no parallax from above
                sc.add_label(f"/object_labels/{o['object_id']}", text,
                             position=(cx, cy, z_of.get(o["floor_id"], self.z_floor) + 0.05))
        self._nav_graph()
        self._frame_camera()
        self.status.content = (f"**{s.name}** v{s.version}: {len(self.rooms)} rooms, "
                               f"{len(self.objects)} objects")
        self.hits.content = ""                    # hits and paths of an older version are gone
        self.path_info.content = PLAN_HINT
        self._clicks = []

    def _outline(self, name: str, room: dict, z: float, colour, thickness: float) -> None:
        poly = np.asarray(room["polygon"], np.float64)
        ring = np.column_stack([poly, np.full(len(poly), z)])
        segs = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
        self.server.scene.add_line_segments(name, segs, colour, thickness=thickness)

    def _box(self, name: str, o: dict, colour, opacity: float | None = None) -> None:
        lo, hi = np.asarray(o["bbox_min"]), np.asarray(o["bbox_max"])
        self.server.scene.add_box(name, colour, tuple(np.maximum(hi - lo, 0.01)),
                                  wireframe=opacity is None, opacity=opacity,
                                  position=tuple((lo + hi) / 2))

    def _nav_graph(self) -> None:
        nodes = self.scene.table("navnodes").to_pylist()
        if not nodes:
            return
        at = {n["navnode_id"]: np.array([n["x"], n["y"], n["z"]]) for n in nodes}
        edges = [e for e in self.scene.table("edges").to_pylist()
                 if e["kind"] in ("nav", "stairs", "interacts")]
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
        sc = self.server.scene
        sc.remove_by_name("/hits")
        text = (text or "").strip()
        if not text:
            self.hits.content = ""
            return []
        try:
            table = self.scene.search(text, k=5)
        except (FailedPrecondition, HeroDBError):
            table = self.scene.search(text, k=5, mode="text")   # no embedder: full text
        rows = [r for r in table.to_pylist() if r["layer"] in ("room", "object")]
        for r in rows:
            nid = r["node_id"]
            if r["layer"] == "object" and nid in self.objects:
                self._box(f"/hits/{nid}", self.objects[nid], HIT, opacity=1.0)
            elif nid in self.rooms:
                self._outline(f"/hits/{nid}", self.rooms[nid], self.z_floor + 0.02, HIT, 0.08)
        self.hits.content = (f"{len(rows)} hits for *{text}*: " + ", ".join(
            f"{r['label'] or r['layer']} #{r['node_id']}" for r in rows)) if rows else \
            f"no hits for *{text}*"
        return [r["node_id"] for r in rows]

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

    def plan(self, start, goal):
        """Plan an interactive path and draw it with the obstacles it moves."""
        sc = self.server.scene
        sc.remove_by_name("/path")
        try:
            result = self.scene.plan_path(tuple(start), tuple(goal), interactive=True)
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
            if i.object_id in self.objects:
                self._box(f"/path/moved/{i.object_id}", self.objects[i.object_id], MOVED, 0.7)
        moved = ", ".join(f"{i.label} #{i.object_id}" for i in result.interactions) or "nothing"
        self.path_info.content = f"path {result.length:.2f} m, moves {moved}"
        return result

    # -- live -------------------------------------------------------------------------------
    def _follow(self) -> None:
        while not self._stop.wait(self.poll):
            try:
                row = self.db.cursor().execute(
                    "SELECT current_version FROM store.scenes WHERE scene_id = ?",
                    [self.scene.scene_id]).fetchall()
                if row and int(row[0][0]) != self.scene.version:
                    self.scene = self.db.scene(self.scene.name)
                    self.draw()
            except Exception:  # noqa: BLE001 - keep following; the next poll retries
                log.exception("following scene %s failed", self.scene.name)
