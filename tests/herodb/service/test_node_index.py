"""The per-version node cache (`convert.NodeIndex`) that GetNode and Subgraph read: for every
id set a walk reaches, it gives exactly the nodes the `store.nodes` SQL path gives."""
from __future__ import annotations

import grpc
import pytest

import herodb
from factories import small_house
from herodb.service import convert
from herodb.service.servicer import MAX_DEPTH
from herodb_client.client import HeroDBClientError


@pytest.fixture(scope="module")
def db(tmp_path_factory, shared_data):
    """The test house and two real MP3D navigation graphs."""
    d = herodb.open(tmp_path_factory.mktemp("node_index") / "db")
    d.write_scene("house", small_house())
    for g in sorted((shared_data / "mp3d-connectivity" / "connectivity").glob("*.json"))[:2]:
        d.ingest(g, g.name.split("_")[0], format="mp3d-connectivity")
    yield d
    d.close()


def _sql_nodes(scene, ids) -> list:
    """What Subgraph and GetNode answered before the cache."""
    return convert.nodes(scene, f"node_id IN ({','.join('?' * len(ids))})", list(ids))


def test_cached_nodes_equal_the_sql_path_for_every_walk(db):
    cases = 0
    for info in db.scenes():
        scene = db.scene(info.name)
        index = convert.NodeIndex.of(scene)
        every = convert.nodes(scene, "TRUE", [])
        assert index.nodes([n.id for n in every]) == every and len(every) > 5
        kinds = sorted({k for k in scene.table("edges")["kind"].to_pylist()})
        starts = [n.id for n in every][::max(1, len(every) // 40)]
        for start in starts:
            for edge_kinds in [set(), *({k} for k in kinds), set(kinds[:2])]:
                for depth, max_nodes in ((0, 10_000), (1, 10_000), (2, 10_000),
                                         (MAX_DEPTH, 10_000), (2, 7)):
                    for ids, _, _ in convert.bfs(scene, start, depth, edge_kinds, max_nodes):
                        assert index.nodes(ids) == _sql_nodes(scene, ids), (info.name, start)
                        cases += 1
    assert cases > 1000
    assert db.derived.peek(scene.scene_id, scene.version, "node_index") is index


def test_missing_ids_are_left_out_like_sql(db):
    scene = db.scene("house")
    index = convert.NodeIndex.of(scene)
    assert index.nodes([999_999]) == [] == _sql_nodes(scene, [999_999])
    assert index.nodes([23, 999_999, 11]) == _sql_nodes(scene, [11, 23]) != []
    assert [n.id for n in index.nodes([23, 11, 23])] == [11, 23]


def test_an_update_gets_its_own_nodes_and_the_old_version_answers_as_before(fresh_server):
    from service_env import client_for
    with client_for(fresh_server, "write") as c:
        old_carton = c.get_node("house", 23)
        before = list(c.subgraph("house", 10, depth=2))
        sid = c.get_scene("house").scene_id
        assert fresh_server.db.derived.peek(sid, 1, "node_index") is not None
        version = c.update_scene("house", [
            {"op": "set_label", "object_id": 22, "label": "fridge"},
            {"op": "remove_object", "object_id": 23}]).version
        after = list(c.subgraph("house", 10, depth=2))
        old = list(c.subgraph("house", 10, depth=2, version=1))
        assert c.get_node("house", 22).label == "fridge"
        assert c.get_node("house", 22, version=1).label == "bed"
        again = c.get_node("house", 23, version=1)
        assert (again.label, again.attributes, again.position.tolist()) == (
            old_carton.label, old_carton.attributes, old_carton.position.tolist())
        with pytest.raises(HeroDBClientError) as gone:
            c.get_node("house", 23)
        assert gone.value.code == grpc.StatusCode.NOT_FOUND
        with pytest.raises(HeroDBClientError) as unknown:
            list(c.subgraph("house", 23, depth=1))
        assert unknown.value.code == grpc.StatusCode.NOT_FOUND
    assert fresh_server.db.derived.peek(sid, version, "node_index") is not None
    labels = {n.id: n.label for h in after for n in h.nodes}
    assert labels[22] == "fridge" and 23 not in labels
    assert [[(n.id, n.label, n.attributes) for n in h.nodes] for h in old] == [
        [(n.id, n.label, n.attributes) for n in h.nodes] for h in before]

