"""Search, grounding and path queries on a stored hand-made scene."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.errors import FailedPrecondition, InvalidArgument, NotFound
from herodb.grounding import split_instruction


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    db = herodb.open(tmp_path_factory.mktemp("q") / "db")
    db.write_scene("house", small_house())
    yield db.scene("house")
    db.close()


def test_vector_search_ranks_by_cosine(scene):
    hits = scene.search(vector=[0, 1, 0, 0], k=3)
    assert hits["node_id"].to_pylist()[:2] == [11, 22]     # bedroom, then the bed
    scores = hits["score"].to_pylist()
    assert scores == sorted(scores, reverse=True)
    assert abs(scores[0] - 1 / np.sqrt(1.01)) < 1e-5


def test_search_filters(scene):
    hits = scene.search(vector=[0, 1, 0, 0], layer="object", room_id=10, k=10)
    assert set(hits["node_id"].to_pylist()) == {20, 21, 23}


def test_text_search_over_captions(scene):
    hits = scene.search("refrigerator", mode="text", k=5)
    assert set(hits["node_id"].to_pylist()) >= {20, 10}   # the object and the room captioning it


def test_precomputed_space_cannot_embed_text(scene):
    with pytest.raises(FailedPrecondition, match="client-supplied"):
        scene.search("bed")


def test_wrong_dimension_and_unknown_space(scene):
    with pytest.raises(InvalidArgument, match="4"):
        scene.search(vector=[1, 0, 0])
    with pytest.raises(FailedPrecondition, match="no vectors in space"):
        scene.search(vector=[1, 0, 0, 0], space="text:all-MiniLM-L6-v2")


@pytest.mark.parametrize("text, target, room", [
    ("Find the bowl on the dining table in the main hall", "bowl on the dining table",
     "main hall"),
    ("go to the bed in the bedroom.", "bed", "bedroom"),
    ("find a chair", "chair", None),
    ("the red carton inside the kitchen", "red carton", "kitchen"),
])
def test_split_instruction(text, target, room):
    assert split_instruction(text) == (target, room)


def test_plan_path_interactive_vs_static(scene):
    start, goal = (0.5, 1.5, 0.0), (7.5, 1.5, 0.0)
    inter = scene.plan_path(start, goal)
    assert inter.reachable
    assert [i.object_id for i in inter.interactions] == [23]
    assert inter.interactions[0].label == "carton"
    assert inter.node_ids[0] == 30 and inter.node_ids[-1] == 37 and 50 in inter.node_ids
    # the carton is the only way through: a static plan to the point stops before the door,
    # and to the node itself there is none
    static = scene.plan_path(start, goal, interactive=False)
    assert static.node_ids[-1] == 33 and static.goal_snap == pytest.approx(4.5)
    assert not static.interactions
    assert not scene.plan_path(30, 37, interactive=False).reachable


def test_plan_path_refined_stays_free(scene):
    r = scene.plan_path(30, 37, refine=True)
    assert r.reachable
    assert r.refined or r.refine_failed
    occ = scene.floor_map(2).occupancy
    xy = np.asarray(r.waypoints)[:, :2]
    cells = np.floor(xy / 0.05).astype(int)
    assert not occ[cells[:, 1], cells[:, 0]].any()
    seeded = [scene.plan_path(30, 37, refine=True, refine_seed=3).waypoints for _ in range(2)]
    assert np.array_equal(*seeded)
    with pytest.raises(InvalidArgument, match="refine_seed"):
        scene.plan_path(30, 37, refine=True, refine_seed=-2)


def test_plan_path_bad_endpoints(scene):
    with pytest.raises(InvalidArgument, match="start"):
        scene.plan_path((0.0, float("nan"), 0.0), 37)
    with pytest.raises(NotFound, match="goal"):
        scene.plan_path(30, 99999)
    with pytest.raises(InvalidArgument, match="unknown path option"):
        scene.plan_path(30, 37, speed=3)


def test_plan_path_connect_ends_starts_at_a_node_in_sight(tmp_path):
    """The small house with the carton drawn in its floor map (as the ingest does). The bedroom's waypoints 34 and 35 left out: from (5.3, 1.5) the default start snaps to
    the nearest waypoint, 36, whose fragment (36, 37) leads nowhere, so the plan ends there;
    with connect_ends the start joins the carton's node 50 in sight through the door (1.3 m)
    and the plan moves the carton into the kitchen, then goes straight on from 33 to the goal
    (the corridor's waypoints dip to y = 0.5). A goal on the bedroom's side, 1.6 m from its
    nearest waypoint (33, in the kitchen), is reached by a straight leg from 50 (with a goal
    radius of 0.5 m: no leg from the kitchen side gets that near, the carton is in the way)."""
    graph = small_house()
    graph.floor_maps[0].occupancy[26:34, 72:80] = 1          # the carton, x 3.6-4.0, y 1.3-1.7
    db = herodb.open(tmp_path / "db")
    db.write_scene("house", graph)
    scene = db.scene("house")
    start = (5.3, 1.5, 0.0)
    plain = scene.plan_path(start, (0.5, 1.5, 0.0), avoid=[34, 35])
    assert plain.node_ids == [36] and plain.goal_snap == pytest.approx(6.0)
    joined = scene.plan_path(start, (0.5, 1.5, 0.0), avoid=[34, 35], connect_ends=True)
    assert joined.node_ids[:2] == [50, 33]
    assert joined.waypoints[-1][:2] == pytest.approx([0.5, 1.5])   # straight on from 33
    assert joined.start_snap == pytest.approx(1.3)
    assert [i.object_id for i in joined.interactions] == [23]
    goal, kw = (4.6, 1.5, 0.0), dict(avoid=[34, 35, 36, 37], goal_radius=0.5)
    assert scene.plan_path((0.5, 1.5, 0.0), goal, **kw).goal_snap == pytest.approx(1.6)
    there = scene.plan_path((0.5, 1.5, 0.0), goal, connect_ends=True, **kw)
    assert there.node_ids[-1] == 50 and there.waypoints[-1][:2] == pytest.approx([4.6, 1.5])
    assert there.goal_snap == pytest.approx(0.0) and [i.object_id for i in there.interactions] == [23]
    db.close()


def test_plan_path_connect_ends_goes_round_what_blocks_the_start(tmp_path):
    """The small house with its table drawn (x 1.5-2.5, y 1-2). From (2.0, 2.35), above the
    table, the default start snaps to waypoint 33 (3, 1.5), whose straight line grazes the
    table's corner, and the plan walks 33-32-31-30. With connect_ends the start joins 30
    (0.5, 1.5) along the free cells round the table's left end, and the message says so; a
    start 0.1 m above the table (inside the robot's margin) first steps out of it."""
    graph = small_house()
    graph.floor_maps[0].occupancy[20:40, 30:50] = 1
    db = herodb.open(tmp_path / "db")
    db.write_scene("house", graph)
    scene = db.scene("house")
    goal = (0.5, 1.5, 0.0)
    assert scene.plan_path((2.0, 2.35, 0.0), goal).node_ids == [33, 32, 31, 30]
    joined = scene.plan_path((2.0, 2.35, 0.0), goal, connect_ends=True)
    assert joined.node_ids == [30] and "start joined to nav node 30" in joined.message
    wp = np.asarray(joined.waypoints)
    assert len(wp) >= 2 and wp[-1][:2] == pytest.approx([0.5, 1.5])
    assert joined.start_snap == pytest.approx(np.linalg.norm(wp[0, :2] - [2.0, 2.35]))
    cells = np.floor(np.vstack([[2.0, 2.35], wp[:, :2]]) / 0.05).astype(int)
    assert not graph.floor_maps[0].occupancy[cells[:, 1], cells[:, 0]].any()
    assert joined.length < 2.5             # against 3.7 m for 33-32-31-30 and the snap
    out = scene.plan_path((2.0, 2.1, 0.0), goal, connect_ends=True)
    assert out.node_ids == [30] and "first stepping 0.18 m" in out.message
    assert out.start_snap == pytest.approx(np.hypot(0.025, 0.175))
    # in the table's margin (0.1 m off) but with a clear line to 33: the plain plan stands
    kept = scene.plan_path((2.6, 1.5, 0.0), goal, connect_ends=True)
    assert kept.node_ids == [33, 32, 31, 30] and "start joined" not in kept.message
    db.close()
