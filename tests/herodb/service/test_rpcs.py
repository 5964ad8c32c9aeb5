"""Every herodb.v1 read RPC against a real server on a loopback port, checked against the
embedded store over the same database."""
from __future__ import annotations

import grpc
import numpy as np
import pyarrow as pa
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

import herodb


@pytest.fixture(scope="module")
def embedded(db_path, server):
    db = herodb.open(db_path)
    yield db
    db.close()


def test_list_and_get_scenes(client):
    scenes = {s.name: s for s in client.list_scenes()}
    assert sorted(scenes) == ["house", "words"]
    house = client.get_scene("house")
    assert house.current_version == 1 and [v.version for v in house.versions] == [1]
    assert house.counts["rooms"] == 2 and house.counts["objects"] == 4
    assert house.counts["navnodes"] == 9
    assert house.versions[0].spaces[0].model_id == "precomputed:toy:4"
    assert house.versions[0].spaces[0].rows == 6 and house.created_at is not None


def test_get_node_of_each_layer(client):
    carton = client.get_node("house", 23)
    assert (carton.layer, carton.label, carton.room_id, carton.floor_id) == ("object", "carton",
                                                                              10, 2)
    np.testing.assert_allclose(carton.position, [3.8, 1.5, 0.25])
    assert carton.attributes["movable"] is True and carton.attributes["interaction_cost"] == 2
    room = client.get_node("house", 11)
    assert room.layer == "room" and room.label == "bedroom"
    assert client.get_node("house", 50).label == "interactive"
    building = client.get_node("house", 1)
    assert building.layer == "building" and building.position is None


def test_list_nodes_filters_and_pages(client):
    objects = client.list_nodes("house", "object")
    assert [n.id for n in objects] == [20, 21, 22, 23]
    assert [n.id for n in client.list_nodes("house", "object", room_id=11)] == [22]
    assert [n.id for n in client.list_nodes("house", "object", movable=True)] == [23]
    assert [n.id for n in client.list_nodes("house", "object", label="TABLE")] == [21]
    assert [n.id for n in client.list_nodes("house", "navnode", kind="interactive")] == [50]
    paged = client.list_nodes("house", "navnode", page_size=4)      # three pages
    assert [n.id for n in paged] == [30, 31, 32, 33, 34, 35, 36, 37, 50]


def test_subgraph_streams_one_chunk_per_hop(client):
    chunks = list(client.subgraph("house", 10, depth=2))
    assert [c.hop for c in chunks] == [0, 1, 2]
    assert [n.id for n in chunks[0].nodes] == [10] and chunks[0].edges == []
    assert {n.id for n in chunks[1].nodes} == {2, 11, 20, 21, 23}   # floor, neighbour, objects
    assert {n.id for n in chunks[2].nodes} == {1, 22}               # building, the bed
    for c in chunks[1:]:
        ids = {n.id for n in c.nodes}
        assert all(e.src in ids or e.dst in ids for e in c.edges)
    nav = list(client.subgraph("house", 33, depth=1, edge_kinds=["interacts"]))
    assert [n.id for n in nav[1].nodes] == [50]
    assert nav[1].edges[0].via_object == 23
    cut = list(client.subgraph("house", 10, depth=3, max_nodes=3))
    assert cut[-1].truncated and sum(len(c.nodes) for c in cut) == 3


def test_search_matches_embedded(client, embedded):
    hits = client.search("house", vector=[1, 0, 0, 0], k=3)
    local = embedded.scene("house").search(vector=[1, 0, 0, 0], k=3)
    assert [h.node_id for h in hits] == local["node_id"].to_pylist() == [10, 20, 21]
    np.testing.assert_allclose([h.score for h in hits], local["score"].to_pylist())
    assert hits[0].layer == "room" and hits[0].label == "kitchen"
    text = client.search("house", "bedroom", mode="text", layer="room")
    assert [h.node_id for h in text] == [11]
    in_room = client.search("house", vector=[0, 0, 1, 0], layer="object", room_id=11)
    assert [h.node_id for h in in_room] == [22]
    words = client.search("words", "fridge", layer="object", k=1)   # embedded by the server
    assert words[0].node_id == 20


def test_ground_rooms_then_objects(client, embedded):
    g = client.ground("words", "find the table in the kitchen")
    assert g.target == "table" and g.room_phrase == "kitchen"
    assert g.rooms[0].room_id == 10 and g.objects[0].object_id == 21
    local = embedded.scene("words").ground("find the table in the kitchen")
    assert [o.object_id for o in g.objects] == [o.object_id for o in local.objects]
    np.testing.assert_allclose([o.score for o in g.objects], [o.score for o in local.objects])
    assert g.objects[0].centroid == [2.0, 1.5, 0.4]


def _carton_price(embedded, cost: float) -> float:
    """What passing the carton (object 23) costs the planner: `cost` over its stored
    P(movable) (planner.costs.expected_cost)."""
    from planner.costs import expected_cost
    objects = embedded.scene("house").table("objects").to_pylist()
    return expected_cost(cost, next(o["movability_score"] for o in objects
                                    if o["object_id"] == 23))


def test_plan_path_interactive_static_and_refined(client, embedded):
    p = client.plan_path("house", (0.5, 1.5, 0.0), (7.5, 1.5, 0.0))
    assert p.reachable and p.node_ids[0] == 30 and p.node_ids[-1] == 37
    assert 50 in p.node_ids and [i.object_id for i in p.interactions] == [23]
    assert p.interactions[0].label == "carton"
    assert p.cost == pytest.approx(p.length + _carton_price(embedded, 2.0))
    assert p.waypoints.shape == (len(p.node_ids), 3)
    # without moving the carton the goal point snaps to the last node reachable
    static = client.plan_path("house", (0.5, 1.5, 0.0), (7.5, 1.5, 0.0), interactive=False)
    assert static.node_ids[-1] == 33 and static.goal_snap == pytest.approx(4.5)
    static = client.plan_path("house", 30, 37, interactive=False)
    assert not static.reachable and static.message and static.interactions == []
    by_id = client.plan_path("house", 30, 33)
    assert by_id.node_ids == [30, 31, 32, 33] and by_id.interactions == []
    to_bed = client.plan_path("words", 30, "the bed in the bedroom")
    assert to_bed.reachable and to_bed.node_ids[-1] in (36, 37)
    refined = client.plan_path("house", 30, 37, refine=True)
    assert refined.refined or refined.refine_failed
    assert np.allclose(refined.waypoints[0][:2], [0.5, 1.5], atol=0.1)


def test_plan_path_served_matches_embedded_field_by_field(client, embedded):
    from planner.poses import path_poses
    for start, goal in [((0.5, 1.5, 0.0), (7.5, 1.5, 0.0)), (30, 33), (33, 30)]:
        served = client.plan_path("house", start, goal)
        local = embedded.scene("house").plan_path(start, goal)
        assert served.node_ids == list(local.node_ids) and served.reachable == local.reachable
        np.testing.assert_array_equal(served.waypoints, np.asarray(local.waypoints))
        np.testing.assert_array_equal(served.poses, path_poses(np.asarray(local.waypoints)))
        assert (served.length, served.cost, served.start_snap, served.goal_snap) == (
            local.length, local.cost, local.start_snap, local.goal_snap)
        assert [(i.object_id, i.label, i.cost, i.node_id, i.position.tolist())
                for i in served.interactions] == [
            (i.object_id, i.label, i.cost, i.node_id, list(i.position))
            for i in local.interactions]


def test_plan_path_packs_its_poses_only_when_asked(client):
    """A request without `packed_poses` (older and other-language clients) gets `waypoints`
    and `poses`; with it, `pose_values` alone; both read back to the same path, as the
    unpacked form from a server that predates the field does."""
    from herodb_client import convert as client_convert
    from herodb_client.client import _set_endpoint
    from herodb_client.pb import herodb_pb2 as pb

    def request(start, goal, **fields) -> pb.PlanPathRequest:
        req = pb.PlanPathRequest(scene=pb.SceneRef(name="house"), **fields)
        _set_endpoint(req.start, start)
        _set_endpoint(req.goal, goal)
        return req

    for start, goal in [((0.5, 1.5, 0.0), (7.5, 1.5, 0.0)), (30, 33), (30, 37)]:
        req = request(start, goal)
        plain = client._call("PlanPath", req)
        req.packed_poses = True
        packed = client._call("PlanPath", req)
        assert len(plain.waypoints) == len(plain.poses) > 1 and not plain.pose_values
        assert not packed.waypoints and not packed.poses
        assert len(packed.pose_values) == 7 * len(plain.poses)
        a, b = client_convert.path(plain), client_convert.path(packed)
        np.testing.assert_array_equal(a.waypoints, b.waypoints)
        np.testing.assert_array_equal(a.poses, b.poses)
        fields = ("reachable", "length", "cost", "node_ids", "start_snap", "goal_snap",
                  "refined", "message", "frame_id")
        assert [getattr(a, f) for f in fields] == [getattr(b, f) for f in fields]
        assert [(i.object_id, i.cost, i.position.tolist()) for i in a.interactions] == [
            (i.object_id, i.cost, i.position.tolist()) for i in b.interactions]
        by_client = client.plan_path("house", start, goal)
        np.testing.assert_array_equal(by_client.poses, a.poses)
        np.testing.assert_array_equal(by_client.waypoints, [[w.x, w.y, w.z]
                                                            for w in plain.waypoints])
    unreachable = request(30, 37, packed_poses=True, mode=pb.PATH_MODE_STATIC)
    none = client_convert.path(client._call("PlanPath", unreachable))
    assert not none.reachable and none.waypoints.shape == (0, 3) and none.poses.shape == (0, 7)


def test_plan_path_options(client, embedded):
    forbid = client.plan_path("house", 30, 37, forbidden_categories=["carton"])
    assert not forbid.reachable
    capped = client.plan_path("house", 30, 37, max_interactions=0)
    assert not capped.reachable
    cheap = client.plan_path("house", 30, 37, interaction_costs={23: 0.5})
    assert cheap.cost == pytest.approx(cheap.length + _carton_price(embedded, 0.5))


def test_sql_arrow_round_trip(client, embedded):
    text = "SELECT object_id, label, centroid FROM objects ORDER BY object_id"
    remote = client.sql(text)
    assert isinstance(remote, pa.Table) and remote.equals(embedded.sql(text))
    assert client.sql("SELECT ? + 1 AS x", [41])["x"].to_pylist() == [42]


def test_query_hql(client, embedded):
    text = ("USE SCENE $scene VERSION $v MATCH (o:Object) WHERE o.room_id = $room "
            "RETURN o.label AS label ORDER BY label")
    params = {"scene": "house", "v": 1, "room": 10}
    remote = client.query(text, params)
    assert remote.equals(embedded.query(text, params))
    assert remote["label"].to_pylist() == ["carton", "refrigerator", "table"]


def test_health_and_reflection(server):
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    health = health_pb2_grpc.HealthStub(channel)
    for name in ("", "herodb.v1.HeroDB"):
        r = health.Check(health_pb2.HealthCheckRequest(service=name), timeout=5)
        assert r.status == health_pb2.HealthCheckResponse.SERVING
    stub = reflection_pb2_grpc.ServerReflectionStub(channel)
    reply = next(stub.ServerReflectionInfo(iter([reflection_pb2.ServerReflectionRequest(
        list_services="")]), timeout=5))
    names = {s.name for s in reply.list_services_response.service}
    assert {"herodb.v1.HeroDB", "grpc.health.v1.Health"} <= names
    channel.close()


def test_subgraph_walks_the_versions_cached_edges(fresh_server):
    from service_env import client_for
    with client_for(fresh_server, "write") as c:
        before = list(c.subgraph("house", 10, depth=1))
        sid = c.get_scene("house").scene_id
        assert fresh_server.db.derived.peek(sid, 1, "edge_index") is not None
        assert 23 in {n.id for n in before[1].nodes}
        version = c.update_scene("house", [{"op": "remove_object", "object_id": 23}]).version
        after = list(c.subgraph("house", 10, depth=1))
        old = list(c.subgraph("house", 10, depth=1, version=1))
    assert 23 not in {n.id for n in after[1].nodes}
    assert all(23 not in (e.src, e.dst) for e in after[1].edges)
    assert fresh_server.db.derived.peek(sid, version, "edge_index") is not None
    assert [[n.id for n in h.nodes] for h in old] == [
        [n.id for n in h.nodes] for h in before]
    assert [[(e.src, e.dst, e.kind) for e in h.edges] for h in old] == [
        [(e.src, e.dst, e.kind) for e in h.edges] for h in before]
