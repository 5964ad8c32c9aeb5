"""The navigation benchmark: metric aggregation on hand-made rows, the agent's ground-truth
collision checks, task kinds, and a small end-to-end run (one house, two tasks)."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from bench import navigation
from bench.agent import World
from bench.tasks import SUCCESS_RADIUS, box_distance, make_tasks, oracle_length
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


def test_tasks_need_interaction_first(blocking_house):
    tasks = make_tasks(blocking_house, 6, seed=0)
    assert tasks and [t.index for t in tasks] == list(range(len(tasks)))
    kinds = [t.kind for t in tasks]
    assert kinds == sorted(kinds, key=lambda k: k == "open")
    assert "blocked" in kinds
    for t in tasks:
        assert t.instruction == f"Find the {t.target.label} in the {t.room_type}"
        assert t.oracle_length <= t.static_length
        assert t.oracle_length == pytest.approx(
            oracle_length(blocking_house, t.floor, t.start[:2], t.target))


def test_small_run_writes_consistent_results(tmp_path):
    out = tmp_path / "nav"
    assert navigation.main(["--houses", "1", "--tasks-per-house", "2", "--seed", "5", "--out",
                            str(out), "--width", "160", "--height", "120", "--stride", "4"]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 4 and {r["method"] for r in rows} == {"baseline", "herodb"}
    for r in rows:
        ne, pl, oracle = float(r["nav_error"]), float(r["path_length"]), float(r["oracle_length"])
        assert bool(int(r["success"])) == (ne <= SUCCESS_RADIUS)
        spl = oracle / max(oracle, pl) if int(r["success"]) else 0.0
        assert float(r["spl"]) == pytest.approx(spl, abs=1e-3)
        assert int(r["pushes"]) == 0 or r["method"] == "herodb"   # the baseline never pushes
    summary = (out / "summary.md").read_text()
    assert "| 1 | non-blocking |" in summary
    s = navigation.summarise([{**r, "house": int(r["house"])} for r in rows], "house")[1]
    sr = np.mean([int(r["success"]) for r in rows if r["method"] == "herodb"])
    assert s["herodb"].sr == pytest.approx(sr)
    assert (out / "navigation.png").stat().st_size > 0
    assert not math.isnan(s["baseline"].ne)
