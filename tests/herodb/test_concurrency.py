"""Readers never see a mix of two versions while a writer commits."""
from __future__ import annotations

import threading
import time

import herodb
from factories import small_house


def _version_graph(v: int):
    # version v has 4 + 40 v objects, so a reader can tell which version it saw
    g = small_house(40 * v, seed=v)
    g.params = {"v": v}
    return g


def test_readers_see_whole_versions(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", _version_graph(1))
        stop = threading.Event()
        seen: list[tuple[int, int, int]] = []
        errors: list[BaseException] = []

        def reader() -> None:
            try:
                while not stop.is_set():
                    row = db.sql("SELECT (SELECT current_version FROM scenes) AS v, "
                                 "(SELECT count(*) FROM objects) AS n, "
                                 "(SELECT count(*) FROM edges WHERE kind = 'contains') AS c"
                                 ).to_pylist()[0]
                    seen.append((row["v"], row["n"], row["c"]))
                    scene = db.scene("house")
                    n = scene.counts()["objects"]
                    seen.append((scene.version, n, n + 3))
            except BaseException as exc:  # noqa: BLE001 - reported below
                errors.append(exc)

        threads = [threading.Thread(target=reader) for _ in range(3)]
        for t in threads:
            t.start()
        for v in range(2, 12):
            db.write_scene("house", _version_graph(v))
        stop.set()
        for t in threads:
            t.join()
        assert not errors, errors
        assert len({v for v, _, _ in seen}) > 1, "readers should overlap several commits"
        for v, n, contains in seen:
            assert n == 4 + 40 * v
            assert contains == n + 3   # building->floor, floor->2 rooms, room->each object


def test_close_interrupts_a_query_still_running_on_a_cursor(tmp_path):
    db = herodb.open(tmp_path / "db")
    cur = db.cursor()
    outcome: list[str] = []
    started = threading.Event()

    def long_query() -> None:
        started.set()
        try:
            cur.execute("SELECT sum(hash(a.range * b.range)) FROM range(200000) a, "
                        "range(200000) b").fetchall()
            outcome.append("finished")
        except Exception as exc:        # noqa: BLE001 - which error is what the test asserts
            outcome.append(type(exc).__name__)

    t = threading.Thread(target=long_query)
    t.start()
    started.wait()
    time.sleep(0.3)
    db.close()                          # DuckDB alone refuses: "connection is busy"
    t.join(timeout=30)
    # interrupted mid-query, or (on a very slow machine) refused because it started too late
    assert len(outcome) == 1 and outcome[0] in {"InterruptException", "ConnectionException"}
    with herodb.open(tmp_path / "db") as again:    # closed for real: the file lock is free
        assert again.scenes() == []
