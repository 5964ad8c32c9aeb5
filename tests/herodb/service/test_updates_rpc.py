"""UpdateScene, ReportInteraction and WatchScene through a real server: write tokens, ABORTED
on a stale expected_version, no lost update among concurrent writers, and a change feed that
sees every version once, in order, also after a reconnect, and ends on shutdown."""
from __future__ import annotations

import threading

import numpy as np

import grpc
import pytest

from herodb.service.server import ServerConfig, start
from herodb_client import HeroDBClientError
from service_env import client_for, fill

WRITERS, ROUNDS = 4, 4
COUNTER = ("SELECT s.current_version AS v, o.caption AS c FROM scenes s JOIN store.objects o "
           "ON o.scene_id = s.scene_id AND o.version = s.current_version "
           "WHERE s.name = 'house' AND o.object_id = 22")


@pytest.fixture
def served(tmp_path, token_file):
    fill(tmp_path / "db")
    s = start(ServerConfig(db=tmp_path / "db", port=0, token_file=token_file, workers=12))
    yield s
    s.stop(grace=2.0)


def test_writes_need_a_write_token_and_stale_versions_abort(served):
    op = {"op": "set_label", "object_id": 21, "label": "desk"}
    with client_for(served, "read") as c:
        with pytest.raises(HeroDBClientError) as err:
            c.update_scene("house", [op])
        assert err.value.code == grpc.StatusCode.PERMISSION_DENIED
    with client_for(served, "write") as c:
        got = c.update_scene("house", [op], expected_version=1)
        assert (got.version, got.ops, got.changed_node_ids) == (2, ["set_label"], [21])
        with pytest.raises(HeroDBClientError) as err:
            c.update_scene("house", [op], expected_version=1)
        assert err.value.code == grpc.StatusCode.ABORTED
        with pytest.raises(HeroDBClientError) as err:
            c.update_scene("house", [{"op": "move_object", "object_id": 21}])
        assert err.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert "ops[0].centroid" in str(err.value)
        report = c.report_interaction("house", 23, False)
        assert report.version == 3 and 23 in report.changed_node_ids
        assert not c.plan_path("house", 33, 34).reachable
        with pytest.raises(HeroDBClientError) as err:
            c.report_interaction("house", 23, True, expected_version=2)
        assert err.value.code == grpc.StatusCode.ABORTED


def test_concurrent_writers_lose_no_update_and_the_feed_sees_each_version_once(served):
    with client_for(served, "write") as c:
        c.update_scene("house", [{"op": "set_label", "object_id": 22, "caption": "0"}])
        start_version = c.sql(COUNTER)["v"][0].as_py()
    seen: list[int] = []
    feed_done = threading.Event()

    def watch() -> None:
        with client_for(served, "read") as c:
            for change in c.watch_scene("house", from_version=start_version):
                seen.append(change.version)
                if change.version == start_version + WRITERS * ROUNDS:
                    feed_done.set()
                    return

    aborted = []

    def writer(i: int) -> None:
        with client_for(served, "write") as c:
            done = 0
            while done < ROUNDS:
                row = c.sql(COUNTER).to_pylist()[0]       # read ...
                op = {"op": "set_label", "object_id": 22, "caption": str(int(row["c"]) + 1)}
                try:                                       # ... modify, write if unchanged
                    c.update_scene("house", [op], expected_version=row["v"])
                    done += 1
                except HeroDBClientError as exc:
                    assert exc.code == grpc.StatusCode.ABORTED
                    aborted.append(i)

    feed = threading.Thread(target=watch)
    feed.start()
    threads = [threading.Thread(target=writer, args=(i,)) for i in range(WRITERS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert feed_done.wait(timeout=30)
    feed.join(timeout=5)
    with client_for(served, "read") as c:
        final = c.sql(COUNTER).to_pylist()[0]
        assert final == {"v": start_version + WRITERS * ROUNDS, "c": str(WRITERS * ROUNDS)}
        assert seen == list(range(start_version + 1, final["v"] + 1))
        # a reconnect resumes after the last version it saw, with nothing missed or repeated
        middle = start_version + 5
        again = []
        for change in c.watch_scene("house", from_version=middle):
            again.append(change)
            if change.version == final["v"]:
                break
        assert [x.version for x in again] == list(range(middle + 1, final["v"] + 1))
        assert all(x.ops == ["set_label"] and x.changed_node_ids == [22] for x in again)


def test_the_feed_ends_cleanly_on_shutdown(tmp_path, token_file):
    fill(tmp_path / "db")
    server = start(ServerConfig(db=tmp_path / "db", port=0, token_file=token_file, workers=4))
    outcome: list = []

    def watch() -> None:
        with client_for(server, "read") as c:
            try:
                outcome.append(list(c.watch_scene("house")))
            except HeroDBClientError as exc:
                outcome.append(exc)

    t = threading.Thread(target=watch)
    t.start()
    with client_for(server, "write") as c:
        c.update_scene("house", [{"op": "set_label", "object_id": 21, "label": "desk"}])
    server.stop(grace=5.0)
    t.join(timeout=20)
    assert not t.is_alive()
    assert len(outcome) == 1 and not isinstance(outcome[0], Exception)
    assert [ch.version for ch in outcome[0]] in ([2], [])


def test_relabel_and_add_reembed_in_a_space_herodb_can_embed_into(tmp_path):
    from service_env import WORDS_SPACE, WordEmbedder

    import herodb
    fill(tmp_path / "db")
    with herodb.open(tmp_path / "db") as db:
        db.update("words", [{"op": "set_label", "object_id": 21, "label": "bed"},
                            {"op": "add_object", "label": "fridge", "bbox_min": [0.2, 0.2, 0],
                             "bbox_max": [0.6, 0.6, 1.8]}])
        es = db.scene("words").embedding_set(WORDS_SPACE)
        expected = WordEmbedder().embed_text(["bed", "fridge"])
        assert np.allclose(es.vectors[es.node_ids == 21][0], expected[0], atol=1e-6)
        [fridge] = [o["object_id"] for o in db.scene("words").table("objects").to_pylist()
                    if o["label"] == "fridge"]
        assert np.allclose(es.vectors[es.node_ids == fridge][0], expected[1], atol=1e-6)
        old = db.scene("words", 1).embedding_set(WORDS_SPACE)
        assert not np.allclose(old.vectors[old.node_ids == 21][0], expected[0])
        # grounding on the new version finds the relabelled object by its new text
        hits = db.scene("words").search("bed", layer="object", k=2)["node_id"].to_pylist()
        assert 21 in hits


def test_listings_follow_each_commit(served):
    """ListScenes and GetScene are read once per commit of the server: a listing read before
    an update is not served after it."""
    with client_for(served, "write") as c:
        before = {s.name: s for s in c.list_scenes()}["house"]
        assert c.get_scene("house").counts["objects"] == before.counts["objects"]
        c.update_scene("house", [{"op": "add_object", "label": "lamp", "room_id": 10,
                                  "bbox_min": [1, 1, 0], "bbox_max": [1.2, 1.2, 0.5]}])
        after = {s.name: s for s in c.list_scenes()}["house"]
        assert after.current_version == before.current_version + 1
        assert [v.version for v in after.versions][-1] == after.current_version
        assert after.counts["objects"] == before.counts["objects"] + 1
        info = c.get_scene("house")
        assert info.current_version == after.current_version
        assert info.counts["objects"] == after.counts["objects"]
        assert c.get_scene("house", before.current_version).counts == before.counts
