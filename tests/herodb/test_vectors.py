from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from herodb.errors import InvalidArgument, NotFound
from herodb.schema import OPEN
from herodb.vectors import LAYERS, VectorIndex, row_schema, table_name

MODEL = "test:space"
DIM = 16
CAPTIONS = ["a wooden chair next to the desk", "a double bed with white pillows",
            "a grey fabric sofa", "a steel refrigerator", "a bathroom sink with a mirror"]


def make_rows(n: int, *, scene_id: int = 1, version: int = 1, seed: int = 0, dim: int = DIM,
              node_start: int = 0) -> tuple[pa.Table, np.ndarray]:
    rng = np.random.default_rng(seed)
    vectors = rng.normal(size=(n, dim)).astype(np.float32)
    ids = np.arange(node_start, node_start + n)
    floors = [None if i % 7 == 0 else int(i % 2) for i in ids]
    labels = [CAPTIONS[i % len(CAPTIONS)].split()[-1] for i in ids]
    table = pa.table({
        "scene_id": pa.array(np.full(n, scene_id), pa.int64()),
        "version": pa.array(np.full(n, version), pa.int64()),
        "layer": [LAYERS[i % len(LAYERS)] for i in ids],
        "node_id": pa.array(ids, pa.int64()),
        "floor_id": pa.array(floors, pa.int64()),
        "room_id": pa.array(ids % 4, pa.int64()),
        "label": labels,
        "text": [CAPTIONS[i % len(CAPTIONS)] for i in ids],
        "vector": pa.FixedSizeListArray.from_arrays(pa.array(vectors.ravel()), dim),
        "to_version": pa.array(np.full(n, version + 1), pa.int64()),  # valid for `version`
    })
    return table, vectors


def brute_force(rows: pa.Table, vectors: np.ndarray, query: np.ndarray, k: int,
                mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    unit = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    scores = unit @ (query / np.linalg.norm(query))
    idx = np.flatnonzero(mask)
    order = idx[np.argsort(-scores[idx], kind="stable")][:k]
    return rows["node_id"].to_numpy()[order], scores[order]


def disk_bytes(root: Path) -> int:
    return sum(f.stat().st_size for f in root.rglob("*") if f.is_file())


@pytest.fixture
def index(tmp_path: Path) -> VectorIndex:
    return VectorIndex(tmp_path / "vectors")


def test_search_matches_numpy_brute_force_with_filters(index: VectorIndex) -> None:
    rows, vectors = make_rows(300)
    other, _ = make_rows(100, scene_id=2, seed=1)
    newer, _ = make_rows(100, version=2, seed=2)
    for table in (rows, other, newer):
        index.add(MODEL, DIM, table)
    query = np.random.default_rng(9).normal(size=DIM).astype(np.float32)
    layer = np.array(rows["layer"].to_pylist())
    floor = np.array([-1 if f is None else f for f in rows["floor_id"].to_pylist()])
    room = rows["room_id"].to_numpy()
    node = rows["node_id"].to_numpy()
    cases = [({}, np.ones(len(node), bool)),
             ({"layer": "object"}, layer == "object"),
             ({"floor_id": 1}, floor == 1),
             ({"room_id": 2, "layer": "room"}, (room == 2) & (layer == "room")),
             ({"node_ids": [3, 5, 8, 13, 21, 34, 999]}, np.isin(node, [3, 5, 8, 13, 21, 34]))]
    for filters, mask in cases:
        got = index.search(MODEL, query, scene_id=1, version=1, k=10, **filters)
        ids, scores = brute_force(rows, vectors, query, 10, mask)
        assert got.column_names == ["node_id", "layer", "floor_id", "room_id", "label", "score"]
        assert got["node_id"].to_pylist() == ids.tolist(), filters
        np.testing.assert_allclose(got["score"].to_numpy(), scores, atol=1e-5)
    sub = index.search(MODEL, query, scene_id=1, version=1, k=400, layer="object")
    assert set(sub["layer"].to_pylist()) == {"object"}
    assert sub.num_rows == (layer == "object").sum()


def test_ann_index_keeps_recall_and_exact_scores(tmp_path: Path) -> None:
    index = VectorIndex(tmp_path / "vectors", ann_min_rows=2000)
    rows, vectors = make_rows(3000, dim=32)
    index.add(MODEL, 32, rows)
    index.optimize()
    table = index._space(MODEL, 32)
    assert any(i.index_type == "IvfSq" for i in table.list_indices())
    rng = np.random.default_rng(3)
    recalls = []
    for _ in range(10):
        query = rng.normal(size=32).astype(np.float32)
        got = index.search(MODEL, query, scene_id=1, version=1, k=10)
        ids, _ = brute_force(rows, vectors, query, 10, np.ones(3000, bool))
        recalls.append(len(set(ids) & set(got["node_id"].to_pylist())) / 10)
        node = got["node_id"].to_numpy()
        unit = vectors[node] / np.linalg.norm(vectors[node], axis=1, keepdims=True)
        exact = unit @ query / np.linalg.norm(query)
        np.testing.assert_allclose(got["score"].to_numpy(), exact, atol=1e-4)
    assert np.mean(recalls) >= 0.9


def test_cross_scene_ann_search_filters_exactly(tmp_path: Path) -> None:
    """With an IVF index over 3 scenes: hits are only rows valid at each scene's version
    (closed rows and rows of a newer, uncommitted version never), recall against numpy."""
    index = VectorIndex(tmp_path / "vectors", ann_min_rows=2000)
    parts = [make_rows(1200, scene_id=sid, seed=sid, dim=32) for sid in (1, 2, 3)]
    old = parts[1][0].set_column(9, "to_version", pa.array(np.full(1200, 2), pa.int64()))
    new = make_rows(1200, scene_id=2, version=2, seed=9, dim=32, node_start=5000)
    uncommitted = make_rows(300, scene_id=3, version=2, seed=11, dim=32, node_start=9000)
    tables = [parts[0][0].drop_columns(["to_version"]), old, new[0].drop_columns(["to_version"]),
              parts[2][0].drop_columns(["to_version"]), uncommitted[0].drop_columns(["to_version"])]
    for t in tables:
        index.add(MODEL, 32, t)
    index.optimize()
    assert any(i.index_type == "IvfSq" for i in index._space(MODEL, 32).list_indices())
    # what each query may see: scene 1 v1, scene 2 v2 (v1 rows closed), scene 3 v1
    seen = pa.concat_tables([tables[0], new[0].drop_columns(["to_version"]), tables[3]])
    seen_vec = np.concatenate([parts[0][1], new[1], parts[2][1]])
    sids, nodes = seen["scene_id"].to_numpy(), seen["node_id"].to_numpy()
    unit = seen_vec / np.linalg.norm(seen_vec, axis=1, keepdims=True)
    allowed = set(zip(sids.tolist(), nodes.tolist()))
    versions = {1: 1, 2: 2, 3: 1}
    rng = np.random.default_rng(5)
    recalls = []
    for _ in range(10):
        query = rng.normal(size=32).astype(np.float32)
        for chosen in ({1, 2, 3}, {2}):
            got = index.search_versions(MODEL, query, {s: versions[s] for s in chosen}, k=10,
                                        all_scenes=len(chosen) == 3)
            assert got.num_rows == 10
            keys = set(zip(got["scene_id"].to_pylist(), got["node_id"].to_pylist()))
            assert keys <= {key for key in allowed if key[0] in chosen}
            idx = np.flatnonzero(np.isin(sids, list(chosen)))
            top = idx[np.argsort(-(unit[idx] @ query), kind="stable")[:10]]
            truth = set(zip(sids[top].tolist(), nodes[top].tolist()))
            recalls.append(len(keys & truth) / 10)
    assert np.mean(recalls) >= 0.9


def test_spaces_and_errors(index: VectorIndex) -> None:
    rows, _ = make_rows(10)
    assert index.add(MODEL, DIM, rows) == 10
    assert index.spaces() == [{"model_id": MODEL, "dim": DIM, "table": table_name(MODEL, DIM),
                               "rows": 10}]
    with pytest.raises(NotFound):
        index.search("other:model", np.ones(DIM), scene_id=1, version=1)
    with pytest.raises(InvalidArgument, match="'vector'"):
        index.search(MODEL, np.ones(DIM + 1), scene_id=1, version=1)
    with pytest.raises(InvalidArgument, match="'vector'"):
        index.search(MODEL, np.full(DIM, np.nan), scene_id=1, version=1)
    with pytest.raises(InvalidArgument, match="row 3, field 'vector'"):
        bad = make_rows(5, dim=DIM + 1)[0]
        wrong = pa.array([[0.5] * DIM] * 3 + [[0.5] * (DIM + 1)] + [[0.5] * DIM],
                         pa.list_(pa.float32()))
        index.add(MODEL, DIM, bad.set_column(8, "vector", wrong))
    nan = make_rows(3)[0]
    vec = np.ones((3, DIM), np.float32)
    vec[1, 4] = np.inf
    with pytest.raises(InvalidArgument, match="row 1, field 'vector'"):
        index.add(MODEL, DIM, nan.set_column(8, "vector", pa.FixedSizeListArray.from_arrays(
            pa.array(vec.ravel()), DIM)))
    with pytest.raises(InvalidArgument, match="layer"):
        index.add(MODEL, DIM, rows.set_column(2, "layer", pa.array(["attic"] * 10)))
    assert index.spaces()[0]["rows"] == 10  # nothing half-written


@pytest.mark.parametrize("filters", [{"layer": "object' OR '1'='1"}, {"scene_id": "1 OR 1=1"},
                                     {"room_id": 1.5}, {"floor_id": True},
                                     {"node_ids": ["1) OR (1=1"]}])
def test_filters_refuse_non_integer_ids_and_unknown_layers(index: VectorIndex,
                                                           filters: dict) -> None:
    index.add(MODEL, DIM, make_rows(10)[0])
    args = {"scene_id": 1, "version": 1} | filters
    with pytest.raises(InvalidArgument):
        index.search(MODEL, np.ones(DIM), **args)


def test_retain_purges_uncommitted_versions(index: VectorIndex) -> None:
    index.add(MODEL, DIM, make_rows(20, version=1)[0])
    index.add(MODEL, DIM, make_rows(20, version=2)[0])
    index.add(MODEL, DIM, make_rows(20, scene_id=2, version=1)[0])
    index.add("test:other", 8, make_rows(5, version=3, dim=8)[0])
    assert index.retain({1: 1, 2: 1}) == 25
    # the rows version 2 closed are open again: the next write starts from version 1
    assert index._space(MODEL).count_rows("to_version = 2") == 0
    assert index.search(MODEL, np.ones(DIM), scene_id=1, version=1, k=100).num_rows == 20
    assert index.search(MODEL, np.ones(DIM), scene_id=2, version=1, k=100).num_rows == 20
    assert {s["model_id"]: s["rows"] for s in index.spaces()} == {MODEL: 40, "test:other": 0}
    assert index.retain({}) == 40


def test_retain_over_many_scenes_repairs_only_the_crashed_one(index: VectorIndex) -> None:
    # 300 committed scenes (a filter naming each one once overflowed LanceDB's SQL parser)
    rows = pa.concat_tables([make_rows(2, scene_id=sid, node_start=sid * 10)[0]
                             for sid in range(1, 301)])
    index.add(MODEL, DIM, rows.drop_columns(["to_version"]))       # open: still current
    index.add(MODEL, DIM, make_rows(3, scene_id=7, version=2, node_start=70)[0])  # crashed
    index.close(MODEL, 7, 2, [70])          # the crashed write closed node 70 of version 1
    last = {sid: 1 for sid in range(1, 301)}
    assert index.retain(last) == 3
    assert index._space(MODEL).count_rows("to_version = 2") == 0     # 70 reopened
    assert index._space(MODEL).count_rows(f"to_version = {OPEN}") == 600
    assert index.search(MODEL, np.ones(DIM), scene_id=7, version=1, k=10).num_rows == 2
    assert index.retain(last) == 0
    assert index.retain({sid: 1 for sid in range(2, 301)}) == 2       # scene 1 unknown


def test_collect_keeps_many_scattered_versions(index: VectorIndex) -> None:
    for version in range(1, 121):
        index.add(MODEL, DIM, make_rows(1, version=version, node_start=version)[0])
    kept = list(range(1, 121, 2))           # 60 runs of one version each
    assert index.collect(1, kept) == 60
    assert all(index.search(MODEL, np.ones(DIM), scene_id=1, version=v).num_rows == 1
               for v in (1, 59, 119))


def test_delete_reclaims_rows_and_disk(index: VectorIndex) -> None:
    for version in (1, 2):
        for part in range(3):
            index.add(MODEL, DIM, make_rows(2000, version=version, seed=part,
                                            node_start=part * 2000)[0])
    index.optimize()
    before = disk_bytes(index.root)
    assert index.collect(1, [2]) == 6000
    assert index.spaces()[0]["rows"] == 6000
    assert index.search(MODEL, np.ones(DIM), scene_id=1, version=1).num_rows == 0
    assert index.search(MODEL, np.ones(DIM), scene_id=1, version=2).num_rows == 10
    middle = disk_bytes(index.root)
    assert middle < 0.7 * before
    assert index.delete(1) == 6000
    assert disk_bytes(index.root) < 0.5 * middle


def test_text_search_finds_captions(index: VectorIndex) -> None:
    rows, _ = make_rows(50)
    index.add(MODEL, DIM, rows)
    index.add(MODEL, DIM, make_rows(50, version=2)[0])
    index.optimize()
    got = index.text_search(MODEL, "pillows", scene_id=1, version=1, k=50)
    texts = dict(zip(rows["node_id"].to_pylist(), rows["text"].to_pylist()))
    assert got.num_rows == 10
    assert all("pillows" in texts[n] for n in got["node_id"].to_pylist())
    rooms = index.text_search(MODEL, "refrigerator", scene_id=1, version=1, k=50, room_id=3)
    assert rooms.num_rows > 0 and set(rooms["room_id"].to_pylist()) == {3}
    # Words absent from every caption, and query syntax, match nothing rather than erroring.
    assert index.text_search(MODEL, "piano", scene_id=1, version=1).num_rows == 0
    assert index.text_search(MODEL, "\" OR ( AND '", scene_id=1, version=1).num_rows == 0
    # Rows appended after the FTS index was built are searched too.
    index.add(MODEL, DIM, make_rows(5, version=3, node_start=1)[0])
    assert index.text_search(MODEL, "pillows", scene_id=1, version=3).num_rows == 1


def test_hybrid_search_fuses_vector_and_text(index: VectorIndex) -> None:
    rows, vectors = make_rows(50)
    index.add(MODEL, DIM, rows)
    index.optimize()
    # The query vector is node 1's, a bed; the text asks for beds too. Node 1 leads both
    # lists, the other beds come in through the text side, the nearest non-beds through the
    # vector side.
    got = index.hybrid_search(MODEL, vectors[1], "bed pillows", scene_id=1, version=1, k=20)
    ids = got["node_id"].to_pylist()
    assert ids[0] == 1
    assert {n for n in range(50) if n % 5 == 1} <= set(ids)
    vector_side = index.search(MODEL, vectors[1], scene_id=1, version=1, k=5)["node_id"]
    non_beds = [n for n in vector_side.to_pylist() if n % 5 != 1][:2]
    assert non_beds and set(non_beds) <= set(ids)
    assert np.all(np.diff(got["score"].to_numpy()) <= 0)
    filtered = index.hybrid_search(MODEL, vectors[3], "bed", scene_id=1, version=1, k=20,
                                   layer="floor")
    assert set(filtered["layer"].to_pylist()) == {"floor"}


def test_many_small_writes_compact_to_few_fragments(index: VectorIndex) -> None:
    for i in range(40):
        index.add(MODEL, DIM, make_rows(25, seed=i, node_start=25 * i)[0])
    table = index._space(MODEL, DIM)
    assert table.stats()["fragment_stats"]["num_fragments"] == 40
    index.optimize()
    assert table.stats()["fragment_stats"]["num_fragments"] <= 2
    assert len(table.list_versions()) == 1
    assert index.search(MODEL, np.ones(DIM), scene_id=1, version=1, k=1000).num_rows == 1000


def test_second_instance_sees_writes_of_the_first(tmp_path: Path) -> None:
    writer = VectorIndex(tmp_path / "vectors")
    reader = VectorIndex(tmp_path / "vectors")
    writer.add(MODEL, DIM, make_rows(10)[0])
    assert reader.search(MODEL, np.ones(DIM), scene_id=1, version=1, k=50).num_rows == 10
    writer.add(MODEL, DIM, make_rows(10, node_start=10)[0])
    assert reader.search(MODEL, np.ones(DIM), scene_id=1, version=1, k=50).num_rows == 20
    writer.delete(1)
    assert reader.search(MODEL, np.ones(DIM), scene_id=1, version=1, k=50).num_rows == 0


def test_appends_stay_current_after_other_writes_and_other_processes(tmp_path: Path) -> None:
    """Appends skip LanceDB's look for a newer table version (`herodb.vectors._Appender`), so
    every other kind of write in the process, by any index on the directory, and a write by
    another process before an index is made, must leave the next append on the latest
    version: no row lost or doubled, no deleted row back."""
    root = tmp_path / "vectors"
    a, b = VectorIndex(root), VectorIndex(root)
    expected: list[int] = []

    def append(index: VectorIndex, start: int) -> None:
        index.add(MODEL, DIM, make_rows(5, seed=start, node_start=start)[0])
        expected.extend(range(start, start + 5))

    def check() -> None:
        got = sorted(a.rows(MODEL, scene_id=1, version=1)["node_id"].to_pylist())
        assert got == sorted(expected)

    for i in range(8):
        append((a, b)[i % 2], 10 * i)
        if i % 3 == 1:
            (b, a)[i % 2].optimize()        # compacts, then prunes every older table version
        if i % 3 == 2:
            (b, a)[i % 2].fold_closes(MODEL, [(1, LAYERS[10 * i % len(LAYERS)], 10 * i, 1, 1)])
            expected.remove(10 * i)         # that row is now closed at version 1 (empty)
        if i % 4 == 3:                      # a scene's rows deleted under the other's handle
            (a, b)[i % 2].add(MODEL, DIM, make_rows(3, scene_id=2)[0])
            (b, a)[i % 2].delete(2)
        check()
    assert a.rows(MODEL, scene_id=2, version=1).num_rows == 0
    script = ("import sys; from herodb.vectors import VectorIndex; "
              "sys.path.insert(0, sys.argv[2]); from test_vectors import make_rows, MODEL, DIM; "
              "i = VectorIndex(sys.argv[1]); i.add(MODEL, DIM, make_rows(5, node_start=500)[0]); "
              "i.optimize()")
    subprocess.run([sys.executable, "-c", script, str(root), str(Path(__file__).parent)],
                   check=True, timeout=120)
    expected.extend(range(500, 505))
    c = VectorIndex(root)                   # a reopen: the process's handles are dropped
    append(c, 600)
    check()


def test_rows_returns_the_stored_vectors_bit_exact(index: VectorIndex) -> None:
    rows, vectors = make_rows(40)
    index.add(MODEL, DIM, rows)
    index.add(MODEL, DIM, make_rows(15, version=2)[0])
    got = index.rows(MODEL, scene_id=1, version=1)
    assert got.num_rows == 40 and got["node_id"].to_pylist() == list(range(40))
    stored = np.asarray(got["vector"].to_pylist(), np.float32)
    np.testing.assert_array_equal(stored, vectors)
    assert got["text"].to_pylist() == rows["text"].to_pylist()


def test_append_takes_only_the_row_schema_and_stores_what_add_stores(index: VectorIndex
                                                                     ) -> None:
    rows, vectors = make_rows(12)
    with pytest.raises(InvalidArgument, match="vector row schema"):
        index.append(MODEL, DIM, rows)      # nullable fields where the schema has none
    exact = pa.Table.from_arrays(rows.columns, schema=row_schema(DIM))
    with pytest.raises(InvalidArgument, match="vector row schema"):
        index.append(MODEL, DIM, exact.drop_columns(["to_version"]))
    assert index.append(MODEL, DIM, exact) == 12
    index.add("test:other", DIM, rows)
    for model in (MODEL, "test:other"):
        got = index.rows(model, scene_id=1, version=1)
        assert got.select(row_schema(DIM).names[:-2]).equals(
            exact.select(row_schema(DIM).names[:-2]))
        np.testing.assert_array_equal(np.asarray(got["vector"].to_pylist(), np.float32),
                                      vectors)
    with pytest.raises(InvalidArgument, match="dimension 16"):
        index.append(MODEL, 8, pa.Table.from_arrays(make_rows(3, dim=8)[0].columns,
                                                    schema=row_schema(8)))


def test_a_model_keeps_one_dimension(index: VectorIndex) -> None:
    index.add(MODEL, DIM, make_rows(3)[0])
    with pytest.raises(InvalidArgument, match="dimension 16"):
        index.add(MODEL, 8, make_rows(3, dim=8)[0])
    # A second VectorIndex (another process) learns the space from the table itself.
    other = VectorIndex(index.root)
    assert other.spaces()[0]["model_id"] == MODEL
    assert other.text_search(MODEL, "chair", scene_id=1, version=1).num_rows == 1


def test_text_defaults_to_label(index: VectorIndex) -> None:
    rows, _ = make_rows(5)
    index.add(MODEL, DIM, rows.drop_columns(["text", "floor_id"]))
    got = index.rows(MODEL, scene_id=1, version=1)
    assert got["text"].to_pylist() == rows["label"].to_pylist()
    assert got["floor_id"].null_count == 5


def test_searches_run_safely_while_writes_compact_and_prune(index: VectorIndex) -> None:
    index.add(MODEL, DIM, make_rows(50)[0])
    errors: list[BaseException] = []
    counts: list[int] = []
    stop = threading.Event()

    def reader() -> None:
        try:
            while not stop.is_set():
                counts.append(index.search(MODEL, np.ones(DIM), scene_id=1, version=1,
                                           k=10_000).num_rows)
                index.text_search(MODEL, "chair", scene_id=1, version=1)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=reader) for _ in range(2)]
    for t in threads:
        t.start()
    for i in range(1, 9):
        index.add(MODEL, DIM, make_rows(50, seed=i, node_start=50 * i)[0])
        index.optimize()
    stop.set()
    for t in threads:
        t.join()
    assert not errors, errors
    assert counts and all(50 <= c <= 450 and c % 50 == 0 for c in counts)
    assert index.search(MODEL, np.ones(DIM), scene_id=1, version=1, k=1000).num_rows == 450


def test_dims_lists_spaces_without_counting_rows(index: VectorIndex, monkeypatch) -> None:
    index.add(MODEL, DIM, make_rows(20, version=1)[0])
    index.add("test:other", 8, make_rows(5, version=1, dim=8)[0])
    assert index.dims() == {s["model_id"]: s["dim"] for s in index.spaces()} == {
        MODEL: DIM, "test:other": 8}
    for table in index._tables.values():
        monkeypatch.setattr(table, "count_rows", lambda *a, **k: pytest.fail("counted rows"))
    assert index.dims() == {MODEL: DIM, "test:other": 8}
