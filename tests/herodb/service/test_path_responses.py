"""PlanPath keeps the response to an unrefined request per committed version: a repeated
request is answered with it (equal to a fresh plan, planned once), a new version is planned
anew while the old one still answers from its own, a deleted scene's responses go with it
(a re-created scene of the same name is planned on its own graph), refined requests are
planned every time (a seeded one repeats its path), and a version keeps at most
PATH_RESPONSES of them."""
from __future__ import annotations

import grpc
import numpy as np
import pytest

from factories import small_house
from herodb_client import HeroDBClientError
from herodb.service import servicer as servicer_module
from service_env import client_for


def _counting(server) -> list[int]:
    """Count the servicer's path searches (each planned, not kept, PlanPath)."""
    calls, plan = [], server.servicer._plan_path

    def counted(*args):
        calls.append(1)
        return plan(*args)

    server.servicer._plan_path = counted
    return calls


def _kept(server, name: str, version: int):
    scene = server.db.scene(name, version)
    return server.db.derived.peek(scene.scene_id, scene.version, "path_responses")


def _same(a, b) -> None:
    assert (a.reachable, list(a.node_ids), a.length, a.cost) == (
        b.reachable, list(b.node_ids), b.length, b.cost)
    np.testing.assert_array_equal(np.asarray(a.waypoints), np.asarray(b.waypoints))
    assert [(i.object_id, i.label, i.cost, i.node_id, list(i.position)) for i in a.interactions
            ] == [(i.object_id, i.label, i.cost, i.node_id, list(i.position))
                  for i in b.interactions]


def test_a_repeated_request_is_planned_once_and_answered_alike(fresh_server):
    planned = _counting(fresh_server)
    local = fresh_server.db.scene("house").plan_path(30, 37)
    with client_for(fresh_server) as c:
        first, again = c.plan_path("house", 30, 37), c.plan_path("house", 30, 37)
        assert len(planned) == 1 and len(_kept(fresh_server, "house", 1)) == 1
        _same(first, local)
        _same(again, local)
        np.testing.assert_array_equal(first.poses, again.poses)
        static = c.plan_path("house", 30, 37, interactive=False)      # another request
        assert len(planned) == 2 and not static.interactions
        for _ in range(2):
            assert c.plan_path("house", 30, 37, refine=True).refined
        assert len(planned) == 4 and len(_kept(fresh_server, "house", 1)) == 2


def test_a_seeded_refinement_is_planned_anew_and_repeats_its_path(fresh_server):
    planned = _counting(fresh_server)
    local = fresh_server.db.scene("house").plan_path(30, 37, refine=True, refine_seed=7)
    assert local.refined
    with client_for(fresh_server) as c:
        served = [c.plan_path("house", 30, 37, refine=True, refine_seed=7) for _ in range(2)]
        assert len(planned) == 2 and all(p.refined for p in served)
        for p in served:              # the seed reached the planner: the embedded path, exactly
            np.testing.assert_array_equal(np.asarray(p.waypoints), np.asarray(local.waypoints))
        assert c.plan_path("house", 30, 37, refine=True, refine_seed=0).refined   # 0 is a seed
        with pytest.raises(HeroDBClientError) as e:
            c.plan_path("house", 30, 37, refine=True, refine_seed=-1)
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert "refine_seed" in e.value.details


def test_a_new_version_is_planned_anew_and_the_old_keeps_its_answer(fresh_server):
    with client_for(fresh_server, "write") as c:
        before = c.plan_path("house", 33, 34)
        assert before.reachable
        c.report_interaction("house", 23, False)                  # version 2: 23 won't open
        assert not c.plan_path("house", 33, 34).reachable
        _same(c.plan_path("house", 33, 34, version=1), before)


def test_a_recreated_scene_is_planned_on_its_own_graph(fresh_server):
    with client_for(fresh_server, "admin") as c:
        assert c.plan_path("house", 33, 34).reachable
        c.delete_scene("house")
        g = small_house()
        g.edges = [e for e in g.edges if 50 not in (e.src, e.dst)]   # no way past 23
        fresh_server.db.write_scene("house", g)
        local = fresh_server.db.scene("house").plan_path(33, 34)
        assert not local.reachable
        _same(c.plan_path("house", 33, 34), local)


def test_a_version_keeps_a_bounded_number_of_responses(fresh_server, monkeypatch):
    monkeypatch.setattr(servicer_module, "PATH_RESPONSES", 3)
    planned = _counting(fresh_server)
    with client_for(fresh_server) as c:
        for goal in (31, 32, 33, 34, 35):
            c.plan_path("house", 30, goal)
        assert len(_kept(fresh_server, "house", 1)) == 3
        c.plan_path("house", 30, 35)                    # among the 3 most recent: kept
        assert len(planned) == 5
        c.plan_path("house", 30, 31)                    # the oldest: dropped, planned again
        assert len(planned) == 6
