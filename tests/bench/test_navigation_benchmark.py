"""The navigation benchmark: metric aggregation on hand-made rows, the agent's ground-truth
collision checks, task kinds, and a small end-to-end run (one house, two tasks)."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from bench import navigation
from bench.agent import World
from bench.tasks import SUCCESS_RADIUS, box_distance, centre_distance, make_tasks, oracle_length
from ingest.sources.synthetic import generate_house


def _row(house, task, method, success, pl, ne, oracle):
    spl = oracle / max(oracle, pl) if success else 0.0
    return {"house": house, "category": "blocking", "task": task, "method": method,
            "success": int(success), "path_length": pl, "nav_error": ne, "spl": spl,
            "oracle_length": oracle}


def test_summary_by_hand():
    rows = [_row(1, 0, "baseline", True, 10.0, 0.5, 5.0), _row(1, 0, "herodb", True, 6.0, 1.0, 5.0),
            _row(1, 1, "baseline", False, 3.0, 4.0, 8.0), _row(1, 1, "herodb", True, 8.0, 0.2, 8.0),
            _row(1, 2, "baseline", True, 4.0, 1.4, 4.0), _row(1, 2, "herodb", False, 2.0, 3.0, 4.0)]
    s = navigation.summarise(rows, "house")[1]
    base, hero = s["baseline"], s["herodb"]
    assert base.sr == pytest.approx(2 / 3) and hero.sr == pytest.approx(2 / 3)
    # PL only over task 0, the one both solved
    assert (base.pl, hero.pl, base.pl_tasks) == (10.0, 6.0, 1)
    assert base.ne == pytest.approx((0.5 + 4.0 + 1.4) / 3)
    assert base.spl == pytest.approx((0.5 + 0 + 1.0) / 3)
    assert hero.spl == pytest.approx((5 / 6 + 1.0 + 0) / 3)


def test_box_distance():
    class Box:
        bbox_min, bbox_max = (1.0, 1.0, 0.0), (2.0, 3.0, 1.0)
    assert box_distance(1.5, 2.0, Box) == 0.0
    assert box_distance(0.0, 2.0, Box) == 1.0
    assert box_distance(5.0, 7.0, Box) == pytest.approx(5.0)


@pytest.fixture(scope="module")
def blocking_house():
    return generate_house(11, rooms=5, mode="blocking")


def test_world_blocks_at_obstacles_until_moved(blocking_house):
    world = World(blocking_house, 0)
    ob = blocking_house.movable_obstacles[0]
    cx, cy = ob.centroid[:2]
    assert world.blocker(cx, cy) is ob
    world.moved.add(ob.instance_id)
    assert world.blocker(cx, cy) is None
    room = blocking_house.rooms_on(0)[0]
    assert world.blocker(room.bounds[0] - 0.05, room.center[1]) == "structure"   # in the wall


def test_an_agent_touching_an_obstacle_may_back_away(blocking_house):
    from bench.agent import _ahead

    world = World(blocking_house, 0)
    ob = blocking_house.movable_obstacles[0]
    lo, hi, c = np.asarray(ob.bbox_min[:2]), np.asarray(ob.bbox_max[:2]), np.asarray(ob.centroid[:2])
    # the side of the doorway obstacle that faces a room (not the door jamb): 0.15 m off it
    sides = [np.array([hi[0] + 0.15, c[1]]), np.array([lo[0] - 0.15, c[1]]),
             np.array([c[0], hi[1] + 0.15]), np.array([c[0], lo[1] - 0.15])]
    here, out = next((p, (p - c) / np.linalg.norm(p - c)) for p in sides
                     if world.blocker(*(p + 0.3 * (p - c) / np.linalg.norm(p - c))) is None)
    assert world.blocker(*here) is ob                               # standing there: blocked
    assert world.blocker(*(here - 0.03 * out), frm=here) is ob      # a step closer is blocked
    assert world.blocker(*(here + 0.03 * out), frm=here) is None    # a step away is not
    # the waypoint the start snapped to, a few cm behind the agent, is skipped; the last stays
    wps = np.array([[*(here - 0.05 * out), 0.0], [*(here + out), 0.0], [*(here + 2 * out), 0.0]])
    assert _ahead(here, wps).tolist() == wps[1:].tolist()
    assert _ahead(here, wps[:1]).tolist() == wps[:1].tolist()


def test_tasks_are_drawn_in_seeded_order_whatever_they_need(blocking_house):
    tasks = make_tasks(blocking_house, 6, seed=0)
    assert len(tasks) == 6 and [t.index for t in tasks] == list(range(6))
    assert [t.instruction for t in tasks] == [t.instruction for t in make_tasks(blocking_house, 6, seed=0)]
    assert [t.start for t in make_tasks(blocking_house, 3, seed=0)] == [t.start for t in tasks[:3]]
    for t in tasks:
        assert t.instruction == f"Find the {t.target.label} in the {t.room_type}"
        assert t.oracle_length <= t.static_length and t.lookalike_length <= t.oracle_length
        assert t.oracle_length == pytest.approx(
            oracle_length(blocking_house, t.floor, t.start[:2], t.target))
        assert t.kind == ("blocked" if not np.isfinite(t.static_length) else
                          "shortcut" if t.static_length - t.oracle_length > 1.0 else "open")


def test_centre_distance():
    class Box:
        centroid = (1.5, 2.0, 0.5)
    assert centre_distance(1.5, 2.0, Box) == 0.0
    assert centre_distance(4.5, 6.0, Box) == pytest.approx(5.0)


def test_small_run_writes_consistent_results(tmp_path):
    out = tmp_path / "nav"
    assert navigation.main(["--houses", "1", "--tasks-per-house", "2", "--seed", "5", "--out",
                            str(out), "--width", "160", "--height", "120", "--stride", "4"]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 4 and {r["method"] for r in rows} == {"baseline", "herodb"}
    for r in rows:
        ne, pl, oracle = float(r["nav_error"]), float(r["path_length"]), float(r["oracle_length"])
        assert bool(int(r["success"])) == (ne <= SUCCESS_RADIUS)       # to the target's centre
        assert int(r["success_footprint"]) >= int(r["success"])      # the footprint is nearer
        assert r["task_kind"] in ("blocked", "shortcut", "open") and int(r["failed_pushes"]) >= 0
        spl = oracle / max(oracle, pl) if int(r["success"]) else 0.0
        assert float(r["spl"]) == pytest.approx(spl, abs=1e-3)
        assert int(r["pushes"]) == 0 or r["method"] == "herodb"   # the baseline never pushes
    summary = (out / "summary.md").read_text()
    assert "| 1 | non-blocking |" in summary
    assert "efficiency filter `kshell`" in summary and "`text` verifier" in summary
    assert "within 1.5 m (2-D Euclidean) of the target's centre" in summary
    s = navigation.summarise([{**r, "house": int(r["house"])} for r in rows], "house")[1]
    sr = np.mean([int(r["success"]) for r in rows if r["method"] == "herodb"])
    assert s["herodb"].sr == pytest.approx(sr)
    assert (out / "navigation.png").stat().st_size > 0
    assert not math.isnan(s["baseline"].ne)
    assert "each push outcome is reported to the database" in summary
    # lifelong: the same tasks in sequence on one database (the ingest reused)
    assert navigation.main(["--houses", "1", "--tasks-per-house", "2", "--seed", "5", "--out",
                            str(out), "--width", "160", "--height", "120", "--stride", "4",
                            "--reuse", "--lifelong"]) == 0
    life = list(csv.DictReader((out / "results.csv").open()))
    versions = [int(r["version"]) for r in life if r["method"] == "herodb"]
    assert versions == sorted(versions)
    assert "Lifelong: HeroDB failed pushes by task index" in (out / "summary.md").read_text()


def test_push_outcomes_go_to_the_database_when_it_records_them():
    from bench.agent import live_updates, report_push

    class Static:
        name, version = "h", 1
    assert not live_updates(Static()) and report_push(Static(), 5, False) is not None

    class Db:
        def scene(self, name, version=None):
            return Live(version)

    class Live:
        name, db, reports = "h", Db(), []

        def __init__(self, version=1):
            self.version = version

        def report_interaction(self, object_id, succeeded, new_centroid=None):
            Live.reports.append((object_id, succeeded, new_centroid))
            return self.version + 1
    assert live_updates(Live())
    nxt = report_push(Live(), 7, False)
    assert nxt.version == 2 and Live.reports == [(7, False, None)]


def test_planned_push_is_matched_to_the_obstacle_hit(blocking_house):
    from bench.agent import _planned_for

    ob = blocking_house.movable_obstacles[0]
    near = np.array([ob.centroid[0] + 0.3, ob.centroid[1], 0.0])
    far = np.array([ob.centroid[0] + 3.0, ob.centroid[1], 0.0])
    assert _planned_for(ob, {11: far, 12: near}) == 12
    assert _planned_for(ob, {11: far}) is None and _planned_for("structure", {12: near}) is None


def _run_dir(path, houses, **settings):
    """A hand-made output folder: two tasks per house, both methods."""
    import argparse
    rows = [{**_row(h, t, m, True, 5.0 + t, 0.5, 4.0), "task_kind": "open", "failed_pushes": 0,
             "success_footprint": 1, "lookalike": 0, "instruction": "Find the bed in the bedroom",
             "static_length": 4.0, "grounded_label": "bed", "pushes": 0, "replans": 0,
             "version": 1, "note": ""} for h in houses for t in (0, 1) for m in navigation.METHODS]
    infos = [{"house": h, "category": "blocking", "seed": h, "movable": 1, "lookalikes": 1,
              "tasks": 2, "ingest_s": math.nan if h == 2 else 10.0 * h, "interactive_nodes": 1,
              "verifier": "text", "live_updates": True, "efficiency": "kshell"} for h in houses]
    args = argparse.Namespace(out=path, **{"seed": 3, "tasks_per_house": 2, "width": 160,
                                           "height": 120, "stride": 4, "lifelong": False,
                                           **settings})
    path.mkdir()
    navigation.write_results(rows, infos, args)
    return rows


def test_runs_split_by_house_merge_into_one(tmp_path):
    import subprocess
    import sys
    a, b = _run_dir(tmp_path / "a", [4, 6]), _run_dir(tmp_path / "b", [2])
    out = tmp_path / "all"
    proc = subprocess.run([sys.executable, "bench/navigation.py", "--merge", str(tmp_path / "a"),
                           str(tmp_path / "b"), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    merged = navigation.read_results(out / "results.csv")
    assert [(r["house"], r["task"], r["method"]) for r in merged] == \
        [(r["house"], r["task"], r["method"]) for r in a + b]
    summary = (out / "summary.md").read_text()
    assert "Houses: 3 procedural houses (seed 3), up to 2 tasks per house" in summary
    assert "Ingest time per house (s): 4: 40.0, 6: 60.0, 2: nan" in summary
    assert "| blocking | 6 |" in summary        # 3 houses x 2 tasks in one category row
    # the same house twice, or other settings, do not merge
    _run_dir(tmp_path / "c", [6])
    _run_dir(tmp_path / "d", [1], stride=8)
    for other, message in (("c", "house 6 is in"), ("d", "has stride = 8")):
        with pytest.raises(SystemExit, match=message):
            navigation.main(["--merge", str(tmp_path / "a"), str(tmp_path / other), "--out",
                             str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="run.json is missing"):
        navigation.main(["--merge", str(tmp_path), "--out", str(tmp_path / "x")])
