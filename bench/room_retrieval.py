"""Room retrieval with and without the Visibility Purification Strategy (paper appendix table).

    python bench/room_retrieval.py --houses 6 --seed 0 --out runs/rooms

Procedural houses with several rooms of one type (seeds searched from `--seed`); queries:
- simple: a room type ("bedroom"), one per type present; success when the top-1 room is any
  room of that type;
- complex: "the bedroom with a desk" for each room of a repeated type that holds a furniture
  label none of its same-type siblings hold; success when the top-1 room is that room.
Built rooms are matched to ground-truth rooms by top-down IoU (polygon vs. room rectangle).

What the embeddings are made from (no image tower offline, only the MiniLM text embedder):
- pipeline, VPS on / off: the ingest with `visibility.purify` true / false, each committed to a
  store under DIR/db and queried with `Scene.search(text, layer="room")`; room vectors are the
  text embeddings of the room captions ("a bedroom with a bed, a wardrobe and a desk"), made
  from the oracle labels of the objects in the room. Purification only acts on image
  embeddings, so these two are expected to be identical; the table reports the largest
  difference between their room vectors as evidence.
- view captions, VPS on / off: the mechanism itself on text: each kept view gets a caption of the
  furniture its oracle category channel shows ("a view of a bed and a desk", most pixels
  first), embedded with the text embedder; the room vector is `ingest.visibility.room_embedding`
  over the views taken in the room with their visibility weights (purify) or plain K-means.
Writes DIR/room_retrieval.csv (one row per query and method), DIR/room_retrieval.md and
DIR/room_retrieval.png.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

import herodb  # noqa: E402
from bench.matching import region_iou  # noqa: E402
from bench.report import markdown_table, pyplot, write_csv  # noqa: E402
from ingest.api import build  # noqa: E402
from ingest.config import VisibilityConfig, from_dict  # noqa: E402
from ingest.pipeline import IngestResult  # noqa: E402
from ingest.sources.synthetic import generate_house  # noqa: E402
from ingest.sources.synthetic.categories import FURNITURE, LABEL_NAMES  # noqa: E402
from ingest.sources.synthetic.model import House, Obstacle  # noqa: E402
from ingest.sources.synthetic.source import SyntheticSource  # noqa: E402
from ingest.visibility import room_embedding  # noqa: E402

EMBEDDER = "text:all-MiniLM-L6-v2"
METHODS = ("pipeline, VPS on", "pipeline, VPS off", "view captions, VPS on",
           "view captions, VPS off")
MATCH_IOU = 0.3
MIN_PIXEL_SHARE = 0.01       # a category shows in a view when it covers 1% of its pixels
FIELDS = ("house", "seed", "kind", "query", "method", "success", "top1_room", "top1_gt",
          "accepted")


@dataclass
class Query:
    kind: str                    # simple | complex
    text: str
    accepted: set[int]           # ground-truth room ids that count as success


def furniture_labels(house: House, room_id: int) -> set[str]:
    return {o.label for o in house.objects if o.room_id == room_id and not isinstance(o, Obstacle)}


def make_queries(house: House) -> list[Query]:
    """Simple queries per room type, complex ones for rooms of a repeated type (module doc)."""
    by_type: dict[str, list[int]] = {}
    for r in house.rooms:
        by_type.setdefault(r.type, []).append(r.id)
    out = [Query("simple", t, set(ids)) for t, ids in sorted(by_type.items())]
    for t, ids in sorted(by_type.items()):
        if len(ids) < 2:
            continue
        for rid in ids:
            others = set().union(*(furniture_labels(house, o) for o in ids if o != rid))
            own = sorted(furniture_labels(house, rid) - others)
            if own:
                out.append(Query("complex", f"the {t} with a {own[0]}", {rid}))
    return out


def pick_houses(n: int, seed: int, rooms: tuple[int, int] = (6, 8), tries: int = 100
                ) -> list[House]:
    """The first `n` houses (seeds seed*1000, seed*1000+1, ...) that have a complex query."""
    out = []
    for i in range(tries):
        house = generate_house(seed * 1000 + i, rooms=rooms, mode="non-blocking")
        if any(q.kind == "complex" for q in make_queries(house)):
            out.append(house)
        if len(out) == n:
            return out
    raise RuntimeError(f"only {len(out)} of {n} houses with repeated room types in {tries} seeds")


def top1_success(ranking: list[int], match: dict[int, int | None], accepted: set[int]) -> bool:
    """Whether the best-ranked built room matches an accepted ground-truth room."""
    return bool(ranking) and match.get(ranking[0]) in accepted


def rank(room_vectors: dict[int, np.ndarray], query: np.ndarray) -> list[int]:
    """Room keys by cosine similarity to the query, best first (ties by key)."""
    q = query / np.linalg.norm(query)
    scored = [(-float(v @ q / np.linalg.norm(v)), k) for k, v in room_vectors.items()]
    return [k for _, k in sorted(scored)]


def match_rooms(result: IngestResult, house: House) -> dict[int, int | None]:
    """Flat built-room index -> ground-truth room id of largest top-down IoU (>= MATCH_IOU)."""
    out = {}
    for i, room in enumerate(result.graph.rooms):       # one-floor houses: all rooms compete
        ious = [region_iou(np.asarray(room.polygon), r.bounds) for r in house.rooms]
        k = int(np.argmax(ious))
        out[i] = house.rooms[k].id if ious[k] >= MATCH_IOU else None
    return out


def pipeline_vectors(result: IngestResult) -> dict[int, np.ndarray]:
    """Flat room index -> the room's vector as the ingest stored it (caption embedding)."""
    index = {r.id: i for i, r in enumerate(result.graph.rooms)}
    out = {}
    for s in result.graph.embeddings:
        for nid, vec in zip(s.node_ids.tolist(), s.vectors):
            if nid in index:
                out[index[nid]] = np.asarray(vec, np.float64)
    return out


def store_ranking(scene, result: IngestResult, text: str) -> list[int]:
    """Flat room indices of the committed scene's rooms, ranked by `Scene.search`."""
    index = {r.id: i for i, r in enumerate(result.graph.rooms)}
    hits = scene.search(text, layer="room", k=max(len(index), 1))
    return [index[n] for n in hits.column("node_id").to_pylist()]


def view_caption(labels: np.ndarray) -> str:
    """'a view of a bed and a desk' from a view's category-id image (furniture only)."""
    ids, counts = np.unique(labels, return_counts=True)
    names = [LABEL_NAMES[int(i)] for i, c in sorted(zip(ids, counts), key=lambda t: -t[1])
             if c >= MIN_PIXEL_SHARE * labels.size and LABEL_NAMES.get(int(i)) in FURNITURE]
    if not names:
        return "a view of an empty room"
    items = [f"{'an' if n[0] in 'aeiou' else 'a'} {n}" for n in names]
    return "a view of " + (items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1])


def view_vectors(result: IngestResult, embedder, purify: bool) -> dict[int, np.ndarray]:
    """Flat room index -> VPS (or plain K-means) room vector over view-caption embeddings."""
    views, rv = result.cloud.views, result.room_views
    feats = embedder.embed_text([view_caption(v.labels) for v in views]).astype(np.float64)
    cfg = VisibilityConfig(purify=purify)
    out = {}
    for j in range(len(result.graph.rooms)):
        mine = np.flatnonzero(rv.room_of_view == j)
        if len(mine):
            out[j], _ = room_embedding(feats[mine], rv.weight[mine], cfg)
    return out


def study_house(house: House, embedder, render: dict, max_views: int, db
                ) -> tuple[list[dict], dict]:
    """Build the house twice (purify on / off), commit both to `db`, answer every query with
    each method."""
    results, scenes = {}, {}
    for purify in (True, False):
        cfg = from_dict({"visibility": {"purify": purify}, "fusion": {"max_views": max_views}})
        results[purify] = build(SyntheticSource(house, **render), config=cfg, embedder=embedder)
        name = f"house{house.seed}-{'vps' if purify else 'plain'}"
        db.write_scene(name, results[purify].graph)
        scenes[purify] = db.scene(name)
    match = match_rooms(results[True], house)
    a, b = pipeline_vectors(results[True]), pipeline_vectors(results[False])
    diff = max((float(np.abs(a[k] - b[k]).max()) for k in a.keys() & b.keys()), default=float("nan"))
    views = {METHODS[2]: view_vectors(results[True], embedder, True),
             METHODS[3]: view_vectors(results[True], embedder, False)}
    rankers = {METHODS[0]: lambda text, vec: store_ranking(scenes[True], results[True], text),
               METHODS[1]: lambda text, vec: store_ranking(scenes[False], results[False], text),
               METHODS[2]: lambda text, vec: rank(views[METHODS[2]], vec),
               METHODS[3]: lambda text, vec: rank(views[METHODS[3]], vec)}
    queries = make_queries(house)
    qvec = embedder.embed_text([q.text for q in queries]).astype(np.float64)
    rows = []
    for q, v in zip(queries, qvec):
        for method in METHODS:
            ranking = rankers[method](q.text, v)
            top = ranking[0] if ranking else None
            rows.append(dict(house=house.seed, seed=house.seed, kind=q.kind, query=q.text,
                             method=method, success=int(top1_success(ranking, match, q.accepted)),
                             top1_room=None if top is None else results[True].graph.rooms[top].caption,
                             top1_gt=None if top is None else match.get(top),
                             accepted=" ".join(map(str, sorted(q.accepted)))))
    info = dict(seed=house.seed, rooms=len(house.rooms), built_rooms=len(results[True].graph.rooms),
                matched=sum(v is not None for v in match.values()),
                types=dict(Counter(r.type for r in house.rooms)),
                views=len(results[True].cloud.views), pipeline_max_diff=diff)
    return rows, info


def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for method in METHODS:
        row = {"method": method}
        for kind in ("simple", "complex", "all"):
            mine = [r for r in rows if r["method"] == method and kind in ("all", r["kind"])]
            row[kind] = f"{sum(r['success'] for r in mine)}/{len(mine)}"
            row[kind + "_rate"] = 100 * sum(r["success"] for r in mine) / max(len(mine), 1)
        out.append(row)
    return out


def plot(summary: list[dict], out: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    kinds = ("simple", "complex", "all")
    x = np.arange(len(kinds))
    for j, row in enumerate(summary):
        ax.bar(x + (j - 1.5) * 0.2, [row[k + "_rate"] for k in kinds], width=0.2, label=row["method"])
    ax.set_xticks(x, kinds)
    ax.set_ylabel("top-1 success (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("Room retrieval with / without Visibility Purification")
    fig.tight_layout()
    fig.savefig(out / "room_retrieval.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from herodb.embed import load_embedder

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--houses", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    ap.add_argument("--stride", type=int, default=4)
    ap.add_argument("--max-views", type=int, default=120)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    embedder = load_embedder(EMBEDDER)
    render = dict(width=args.width, height=args.height, stride=args.stride)
    rows, infos = [], []
    with herodb.open(args.out / "db") as db:
        for house in pick_houses(args.houses, args.seed):
            t0 = time.perf_counter()
            r, info = study_house(house, embedder, render, args.max_views, db)
            rows += r
            infos.append(info)
            print(f"house seed {house.seed}: {len(r) // len(METHODS)} queries, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
    write_csv(args.out / "room_retrieval.csv", rows, FIELDS)
    summary = summarise(rows)
    lines = ["# Room retrieval (Visibility Purification ablation)", "",
             f"{len(infos)} procedural houses (seeds {', '.join(str(i['seed']) for i in infos)}), "
             f"frames {args.width}x{args.height}, pose stride {args.stride}, up to "
             f"{args.max_views} kept views. Embedder: {EMBEDDER} (text only; no image tower "
             "offline). Pipeline rows: room vectors = caption embeddings from oracle object "
             "labels; view-caption rows: per-view captions of the oracle category channel, "
             "aggregated by `room_embedding` with visibility weights (VPS on) or plain K-means "
             "(VPS off). Pipeline rows rank with `Scene.search` on the committed scenes. Top-1 "
             "success. Paper (2 HM3D scenes, CLIP): w/o VPS 8/10, 6/10, 14/20; w/ VPS 10/10, "
             "10/10, 20/20.", ""]
    lines += markdown_table(summary, (("method", "Method"), ("simple", "Simple"),
                                      ("complex", "Complex"), ("all", "All")))
    lines += ["", "| House seed | GT rooms | Built rooms (matched) | Room types | Views | "
              "max abs diff of pipeline room vectors, VPS on vs off |", "|---|---|---|---|---|---|"]
    lines += [f"| {i['seed']} | {i['rooms']} | {i['built_rooms']} ({i['matched']}) | "
              f"{', '.join(f'{t} x{c}' for t, c in i['types'].items())} | {i['views']} | "
              f"{i['pipeline_max_diff']:.3g} |" for i in infos]
    lines += ["", "## Queries", ""] + markdown_table(
        [r for r in rows], (("house", "House"), ("kind", "Kind"), ("query", "Query"),
                            ("method", "Method"), ("success", "OK"), ("top1_room", "Top-1 room caption")))
    text = "\n".join(lines) + "\n"
    (args.out / "room_retrieval.md").write_text(text)
    print("\n".join(lines[:20]))
    plot(summary, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
