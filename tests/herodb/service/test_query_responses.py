"""Query keeps the response to a read of one committed version: a repeated request is
answered with it (equal to the embedded rows, run once), a new version is read anew while an
older one still answers from its own, a deleted scene's responses go with it; reads of every
scene, procedures, EXPLAIN and failed queries run every time; a response built while
something committed is not kept; a version keeps a bounded number of bounded responses."""
from __future__ import annotations

import grpc
import pytest

from factories import small_house
from herodb.model import EmbeddingSet
from herodb.service import servicer as servicer_module
from herodb_client import HeroDBClientError
from service_env import client_for

IN_ROOM = ("USE SCENE house MATCH (o:Object) WHERE o.room_id = $room "
           "RETURN o.id AS id, o.label AS label ORDER BY id")


def _counting(server) -> list[str]:
    """The texts of the queries the servicer ran (not answered from a kept response)."""
    ran, query = [], server.servicer._query

    def counted(text, *args):
        ran.append(text)
        return query(text, *args)

    server.servicer._query = counted
    return ran


def _kept(server, name: str, version: int):
    scene = server.db.scene(name, version)
    return server.db.derived.peek(scene.scene_id, scene.version, "query_responses")


def test_a_repeated_query_runs_once_and_answers_alike(fresh_server):
    ran = _counting(fresh_server)
    local = fresh_server.db.query(IN_ROOM, {"room": 10})
    with client_for(fresh_server) as c:
        first, again = c.query(IN_ROOM, {"room": 10}), c.query(IN_ROOM, {"room": 10})
        assert len(ran) == 1 and len(_kept(fresh_server, "house", 1)) == 1
        assert first.equals(local) and again.equals(local)
        assert first["label"].to_pylist() == ["refrigerator", "table", "carton"]
        other = c.query(IN_ROOM, {"room": 11})                 # other parameters: run
        assert len(ran) == 2 and other.equals(fresh_server.db.query(IN_ROOM, {"room": 11}))
        c.query(IN_ROOM, {"room": 10}, max_rows=5)             # another row limit: run
        assert len(ran) == 3


def test_a_new_version_is_read_anew_and_the_old_keeps_its_answer(fresh_server):
    with client_for(fresh_server, "write") as c:
        before = c.query(IN_ROOM, {"room": 10})
        assert 23 in before["id"].to_pylist()
        c.update_scene("house", [{"op": "remove_object", "object_id": 23}])   # version 2
        after = c.query(IN_ROOM, {"room": 10})
        assert after["id"].to_pylist() == [i for i in before["id"].to_pylist() if i != 23]
        old = c.query(IN_ROOM.replace("USE SCENE house", "USE SCENE house VERSION 1"),
                      {"room": 10})
        assert old.equals(before)


def test_a_recreated_scene_is_read_from_its_own_rows(fresh_server):
    with client_for(fresh_server, "admin") as c:
        assert c.query(IN_ROOM, {"room": 10}).num_rows == 3
        c.delete_scene("house")
        g = small_house()
        g.objects = [o for o in g.objects if o.id != 20]
        g.edges = [e for e in g.edges if 20 not in (e.src, e.dst)]
        g.embeddings = [EmbeddingSet(e.model_id, e.node_ids[e.node_ids != 20],
                                     e.vectors[e.node_ids != 20]) for e in g.embeddings]
        fresh_server.db.write_scene("house", g)
        assert c.query(IN_ROOM, {"room": 10})["id"].to_pylist() == [21, 23]


def test_reads_beyond_one_version_and_failures_run_every_time(fresh_server):
    ran = _counting(fresh_server)
    texts = ["USE SCENES * MATCH (o:Object) RETURN count(*) AS n",
             "EXPLAIN " + IN_ROOM,
             "USE SCENE house CALL path(30, 37) YIELD reachable RETURN reachable"]
    with client_for(fresh_server) as c:
        for text in texts:
            for _ in range(2):
                c.query(text, {"room": 10} if "$room" in text else None)
        assert len(ran) == 2 * len(texts)
        for _ in range(2):
            with pytest.raises(HeroDBClientError) as e:
                c.query(IN_ROOM, {"room": 10}, max_rows=1)
            assert e.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert len(ran) == 2 * len(texts) + 2
        with pytest.raises(HeroDBClientError) as e:
            c.query(IN_ROOM.replace("house", "nowhere"), {"room": 10})
        assert e.value.code == grpc.StatusCode.NOT_FOUND
    assert not _kept(fresh_server, "house", 1)          # none kept


def test_a_response_built_while_something_commits_is_not_kept(fresh_server):
    query = fresh_server.servicer._query

    def committing(*args):
        response = query(*args)
        fresh_server.db.write_scene("other", small_house())    # a commit meanwhile
        return response

    fresh_server.servicer._query = committing
    with client_for(fresh_server) as c:
        assert c.query(IN_ROOM, {"room": 10}).num_rows == 3
    assert len(_kept(fresh_server, "house", 1)) == 0


def test_a_version_keeps_a_bounded_number_of_small_responses(fresh_server, monkeypatch):
    monkeypatch.setattr(servicer_module, "QUERY_RESPONSES", 2)
    ran = _counting(fresh_server)
    with client_for(fresh_server) as c:
        for room in (10, 11, 12):
            c.query(IN_ROOM, {"room": room})
        assert len(_kept(fresh_server, "house", 1)) == 2
        c.query(IN_ROOM, {"room": 12})                     # among the 2 most recent: kept
        assert len(ran) == 3
        c.query(IN_ROOM, {"room": 10})                     # the oldest: dropped, run again
        assert len(ran) == 4
        monkeypatch.setattr(servicer_module, "QUERY_RESPONSE_BYTES", 64)
        text = IN_ROOM.replace("o.label AS label", "o.label AS name")
        for _ in range(2):                                 # over the size: never kept
            c.query(text, {"room": 10})
        assert len(ran) == 6
