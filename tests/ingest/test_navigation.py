import base64
import io
import json
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer

import networkx as nx
import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from herodb.errors import FailedPrecondition, InvalidArgument
from ingest.config import NavigationConfig
from ingest.navigation import ObstacleCandidate, TextVerifier, VlmVerifier, make_verifier
from ingest.sources.synthetic.categories import STRUCTURE


def _candidate(label: str, crop=True) -> ObstacleCandidate:
    rng = np.random.default_rng(0)
    return ObstacleCandidate(object_id=1, position=np.zeros(3), half_extents=np.ones(2) * 0.2,
                             label=label, crop=rng.integers(0, 255, (20, 30, 3), dtype=np.uint8) if crop else None,
                             scene=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))


@pytest.fixture
def fake_vlm():
    """A local OpenAI-compatible endpoint answering '1' when the prompt's label is 'carton'."""
    seen = []

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self):
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            seen.append((self.path, dict(self.headers), body))
            text = body["messages"][0]["content"][0]["text"]
            reply = {"choices": [{"message": {"role": "assistant",
                                              "content": "1" if "'carton'" in text else "0"}}]}
            data = json.dumps(reply).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *args):
            pass

    server = HTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_port}/v1", seen
    server.shutdown()


def test_vlm_verifier_sends_crop_and_scene_at_temperature_zero(fake_vlm):
    url, seen = fake_vlm
    v = VlmVerifier(url, "gemini-2.5-pro", api_key="k3y")
    assert v.is_movable(_candidate("carton")) is True
    assert v.is_movable(_candidate("pillar")) is False
    assert v.is_movable(_candidate("carton", crop=False)) is False     # nothing to show: no call
    assert v.calls == 2 and len(seen) == 2
    path, headers, body = seen[0]
    assert path == "/v1/chat/completions"
    assert headers["Authorization"] == "Bearer k3y"
    assert body["temperature"] == 0 and body["model"] == "gemini-2.5-pro"
    images = [c["image_url"]["url"] for c in body["messages"][0]["content"] if c["type"] == "image_url"]
    assert len(images) == 2
    sizes = [Image.open(io.BytesIO(base64.b64decode(u.split(",", 1)[1]))).size for u in images]
    assert sizes == [(30, 20), (64, 48)]       # the crop, then the scene view


def test_vlm_verifier_errors_are_clear():
    with pytest.raises(InvalidArgument, match="vlm_url"):
        make_verifier(NavigationConfig(verifier="vlm"))
    v = VlmVerifier("http://127.0.0.1:9/v1", "m", timeout=2)
    with pytest.raises(FailedPrecondition, match="127.0.0.1:9"):
        v.is_movable(_candidate("carton"))


def test_text_verifier_judges_labels_by_general_descriptions():
    v = TextVerifier()
    assert [v.is_movable(_candidate(x)) for x in ("carton", "Ball", "trolley", "bag")] == [True] * 4
    assert [v.is_movable(_candidate(x)) for x in ("wall", "heavy cabinet", "bed", "sofa", "")] == [False] * 5
    assert v.calls == 9
    # a general model, not a table of the generator's names: it may be fooled by a look-alike
    assert v.score(_candidate("storage box")) > 0.5
    c = _candidate("x")
    c.caption = "a cardboard box"
    assert v.is_movable(c)                      # the caption is what it reads when there is one
    assert isinstance(make_verifier(NavigationConfig()), TextVerifier)   # the offline default
    with pytest.raises(InvalidArgument, match="verifier"):
        make_verifier(NavigationConfig(verifier="oracle"))


def test_movable_obstacles_at_doorways_become_interactive_and_walls_never(house_result):
    result, src = house_result
    house = src.ground_truth()
    g = result.graph
    objects = {o.id: o for o in g.objects}
    interactive = [objects[n.object_id] for n in g.navnodes if n.kind == "interactive"]
    for ob in house.movable_obstacles:
        near = [o for o in interactive if np.hypot(*(np.array(o.centroid[:2]) - ob.centroid[:2])) < 0.5]
        assert near, f"movable {ob.label} at {ob.centroid[:2]} ({ob.role}) is not an interactive node"
        assert all(o.movable and o.movability_source == "text" for o in near)
    structure = {i for i, name in result.cloud.label_names.items() if name in STRUCTURE}
    for k, obj in enumerate(result.objects.objects):
        if any(objects[n.object_id] is g.objects[k] for n in g.navnodes if n.kind == "interactive"):
            labels = result.cloud.semantic[obj.points_idx]
            assert np.isin(labels, list(structure)).mean() < 0.5, "a wall became interactive"
    # a fixed look-alike becomes interactive only by the verifier's own judgement of its label
    # (a "storage box" reads as a box: a failed push is what corrects that), never a pillar
    verifier = TextVerifier()
    for ob in house.obstacles:
        if not ob.movable:
            taken = [o for o in interactive if np.hypot(*(np.array(o.centroid[:2]) - ob.centroid[:2])) < 0.3]
            assert all(verifier.is_movable(_candidate(o.label)) for o in taken)
            assert not taken or ob.label != "pillar"


def test_nav_graph_is_connected_and_lies_in_navigable_space(house_result):
    result, _ = house_result
    g = result.graph
    nx_graph = nx.Graph()
    nx_graph.add_nodes_from(n.id for n in g.navnodes)
    nx_graph.add_edges_from((e.src, e.dst) for e in g.edges if e.kind in ("nav", "interacts", "stairs"))
    assert len(g.navnodes) > 20
    (fm,) = g.floor_maps
    for n in g.navnodes:
        if n.kind == "free":
            r = int((n.y - fm.origin[1]) / fm.resolution)
            c = int((n.x - fm.origin[0]) / fm.resolution)
            assert fm.navigable[r, c]
    # the graph splits only where the navigable space does: a pocket of floor the robot cannot
    # leave (between the bed, the wardrobe and the walls) has its own fragment
    region, _ = ndimage.label(fm.navigable)
    by_id = {n.id: n for n in g.navnodes}

    def regions(component):
        return {region[int((by_id[i].y - fm.origin[1]) / fm.resolution),
                       int((by_id[i].x - fm.origin[0]) / fm.resolution)]
                for i in component if by_id[i].kind == "free"}
    main, *rest = sorted(nx.connected_components(nx_graph), key=len, reverse=True)
    assert len(main) > 0.9 * len(g.navnodes)
    for fragment in rest:
        assert not regions(fragment) & regions(main)


def test_stairs_join_the_floors_where_the_scan_climbed(two_floor_cloud):
    from types import SimpleNamespace

    from ingest.floors import detect_floors
    from ingest.navigation import build_navigation, stairs_links
    from ingest.rooms import segment_rooms

    cloud, house = two_floor_cloud
    floors = detect_floors(cloud)
    layouts = segment_rooms(cloud, floors)
    no_objects = SimpleNamespace(objects=[], labels=np.full(len(cloud), -1))
    navs = build_navigation(cloud, floors, layouts, no_objects, NavigationConfig(), None)
    assert [len(n.graph) > 10 for n in navs] == [True, True]
    links = stairs_links(cloud, floors, navs)
    assert links
    floor_of = {int(i): n.floor for n in navs for i in n.graph.ids}
    stair = house.stairs[0]
    for a, b in links:
        assert {floor_of[a], floor_of[b]} == {0, 1}
        xy = [next(n.graph.xyz[n.graph.ids == i][0, :2] for n in navs if i in n.graph.ids) for i in (a, b)]
        # the lower end near the stairs' foot, the upper near their head, as near as the kept
        # poses allow (every 12th: a few metres apart)
        low, high = sorted(((floor_of[i], p) for i, p in zip((a, b), xy)), key=lambda t: t[0])
        assert np.linalg.norm(low[1] - np.array(stair.bottom[:2])) < 4.0
        assert np.linalg.norm(high[1] - np.array(stair.top[:2])) < 4.0


class _ColourEmbedder:
    """Image tower by hand: an image's vector is its mean colour; the 'movable' prompt is red."""

    model_id, dim, has_image_tower = "test:colour", 3, True

    def embed_text(self, texts):
        return np.array([[1.0, 0, 0] if "movable" in t else [0, 0, 1.0] for t in texts], np.float32)

    def embed_images(self, images):
        v = np.array([im.reshape(-1, 3).mean(axis=0) for im in images], np.float32) + 1e-3
        return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_clip_verifier_compares_the_crop_with_movable_and_fixed_prompts():
    from ingest.navigation import ClipVerifier

    v = ClipVerifier(_ColourEmbedder())
    red, blue = _candidate("x"), _candidate("x")
    red.crop = np.zeros((8, 8, 3), np.uint8) + np.array([200, 0, 0], np.uint8)
    blue.crop = np.zeros((8, 8, 3), np.uint8) + np.array([0, 0, 200], np.uint8)
    assert v.is_movable(red) and not v.is_movable(blue)
    assert v.score(red) > 0.99 and v.calls == 3
    assert not v.is_movable(_candidate("x", crop=False))
    with pytest.raises(FailedPrecondition, match="image tower"):
        make_verifier(NavigationConfig(verifier="clip"), embedder=None)


def _room_cloud(hidden_foot: bool) -> tuple[np.ndarray, np.ndarray]:
    """A 4 x 4 m room (walls at x, y = 0 and 4, 0.2-2.2 m high every 5 cm; its east wall x = 4
    sampled every 10 cm along y, so its raster has one-cell gaps), floor seen only at
    x < 2, a ceiling at 2.55 m. The north wall's stretch x 1-3 is seen only above 1.6 m when
    `hidden_foot` (something unbuilt in front hid its foot), else not at all."""
    pts = []
    heights = np.arange(0.2, 2.21, 0.05)
    for along, step in ((np.arange(0.0, 4.001, 0.05), None), (np.arange(0.0, 4.001, 0.1), "east")):
        for z in heights:
            if step == "east":
                pts.append(np.c_[np.full(len(along), 4.0), along, np.full(len(along), z)])
                continue
            pts.append(np.c_[along, np.zeros(len(along)), np.full(len(along), z)])      # south
            pts.append(np.c_[np.zeros(len(along)), along, np.full(len(along), z)])      # west
            north = along[(along < 1.0) | (along > 3.0) | (hidden_foot and z >= 1.6)]
            pts.append(np.c_[north, np.full(len(north), 4.0), np.full(len(north), z)])
    gx, gy = np.meshgrid(np.arange(0.05, 1.99, 0.05), np.arange(0.05, 3.96, 0.05))
    pts.append(np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)])                       # floor
    cx, cy = np.meshgrid(np.arange(0.05, 3.96, 0.1), np.arange(0.05, 3.96, 0.1))
    pts.append(np.c_[cx.ravel(), cy.ravel(), np.full(cx.size, 2.55)])                  # ceiling
    xyz = np.vstack(pts)
    return xyz, np.full(len(xyz), -1)


@pytest.mark.parametrize("hidden_foot", [False, True])
def test_unseen_floor_that_walls_enclose_is_known_even_behind_a_wall_seen_only_high(hidden_foot):
    from ingest.floors import FloorInterval
    from ingest.fusion import FusedCloud
    from ingest.navigation import navigable_area
    from ingest.rooms import BevGrid, FloorLayout

    xyz, owner = _room_cloud(hidden_foot)
    grid = BevGrid((-0.5, -0.5), 0.05, (100, 100))
    empty = np.zeros(grid.shape, bool)
    layout = FloorLayout(0, grid, np.arange(len(xyz)), empty, empty, np.zeros(grid.shape),
                         np.zeros(grid.shape, int))
    cloud = FusedCloud(xyz=xyz, rgb=np.zeros((len(xyz), 3), np.uint8))
    area = navigable_area(cloud, FloorInterval(0, 0.0, 2.6), layout, owner, NavigationConfig())

    def at(x, y):
        return area.occupancy[int((y + 0.5) / 0.05), int((x + 0.5) / 0.05)]
    assert at(1.0, 2.0) == 0 and at(4.0, 2.0) == 1 and at(4.3, 2.0) == 255   # seen floor, wall, outside
    if hidden_foot:
        # the unseen half is enclosed (the high wall and the sparse east wall close it)...
        assert at(3.0, 1.0) == 0 and at(3.0, 3.5) == 0 and area.navigable[int(2.5 / 0.05), int(3.5 / 0.05)]
        # ...but the wall seen only high is no floor: it stays unknown, never free
        assert at(2.0, 4.0) == 255
    else:
        # a 2 m gap in the north wall: the unseen half joins the outside and stays unknown
        assert at(3.0, 1.0) == 255 and at(2.0, 4.0) == 255
