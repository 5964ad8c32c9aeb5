"""Grounding real language: the 155 Nr3D utterances of ScanNet scene0000_00 (paper appendix
"full instruction vs part instruction").

    python bench/grounding_nr3d.py --out runs/nr3d

Ingests the scene's point cloud (`../shared/data/scannet-scene0000_00`, format
`scannet-pointcloud`) into a HeroDB store: objects are segmented from geometry and colour, and
named in the oracle-label setting (the majority NYU40 class of their points' ScanNet labels;
no vision-language weights offline). Object vectors are MiniLM text embeddings of those labels'
captions. Each utterance `[target_class, text]` is grounded two ways and with two queries:
- `Scene.ground` (room-then-object grounding) and plain object search (`Scene.search`, layer
  object), top-1;
- the full utterance, or only its target class noun ("part instruction").
Success: the top-1 object's label is the target's NYU40 class (the raw Nr3D class mapped by
ScanNet's `scannetv2-labels.combined.tsv`; e.g. stool -> otherprop, trash can ->
otherfurniture, kitchen cabinets -> cabinet). Nr3D gives no target instance here, so this is
class accuracy, not Acc@IoU. Baseline: chance, the expected success of a uniformly random
built object (share of built objects of the target's class).
Writes DIR/grounding_nr3d.csv (one row per utterance, method and query), DIR/grounding_nr3d.md
and DIR/grounding_nr3d.png.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Callable

sys.path[:0] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

import herodb  # noqa: E402
from bench.report import markdown_table, pyplot, write_csv  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "scannet-scene0000_00"
SCENE = "scene0000_00"
QUERIES = ("full utterance", "class noun")
METHODS = ("ground", "object search")
FIELDS = ("index", "target_class", "nyu40_class", "method", "query", "text", "top1_label",
          "success")


def load_utterances(path: Path) -> list[tuple[str, str]]:
    data = json.loads(path.read_text())
    items = data[SCENE] if isinstance(data, dict) else data
    return [(str(c), str(t)) for c, t in items]


def raw_to_nyu40(tsv: Path) -> dict[str, str]:
    """ScanNet raw category (and its normalised category) -> NYU40 class name."""
    out: dict[str, str] = {}
    with tsv.open(newline="") as f:
        for row in csv.DictReader(f, delimiter="\t"):
            out.setdefault(row["raw_category"], row["nyu40class"])
            out.setdefault(row["category"], row["nyu40class"])
    return out


def top1_label(scene, text: str, method: str) -> str | None:
    if method == "ground":
        hits = scene.ground(text).objects
        return hits[0].label if hits else None
    t = scene.search(text, layer="object", k=1)
    return t.column("label").to_pylist()[0] if len(t) else None


def class_accuracy(top1: list[str | None], wanted: list[str]) -> float:
    """% of utterances whose top-1 label equals the wanted class."""
    if not wanted:
        return float("nan")
    return 100.0 * sum(a == b for a, b in zip(top1, wanted)) / len(wanted)


def chance(labels: list[str | None], wanted: list[str]) -> float:
    """% expected from a uniformly random built object."""
    n = Counter(labels)
    return 100.0 * float(np.mean([n[w] / max(len(labels), 1) for w in wanted])) if wanted else float("nan")


def evaluate(scene, utterances: list[tuple[str, str]], nyu: Callable[[str], str]) -> list[dict]:
    rows = []
    for i, (cls, text) in enumerate(utterances):
        for method in METHODS:
            for query, q in zip(QUERIES, (text, cls)):
                label = top1_label(scene, q, method)
                rows.append(dict(index=i, target_class=cls, nyu40_class=nyu(cls), method=method,
                                 query=query, text=q, top1_label=label,
                                 success=int(label == nyu(cls))))
    return rows


def summarise(rows: list[dict], object_labels: list[str | None]) -> list[dict]:
    classes = sorted({r["target_class"] for r in rows})
    out = []
    for method in METHODS:
        for query in QUERIES:
            mine = [r for r in rows if r["method"] == method and r["query"] == query]
            row = {"method": method, "query": query, "n": len(mine),
                   "all": class_accuracy([r["top1_label"] for r in mine], [r["nyu40_class"] for r in mine])}
            for c in classes:
                sub = [r for r in mine if r["target_class"] == c]
                row[c] = class_accuracy([r["top1_label"] for r in sub], [r["nyu40_class"] for r in sub])
            out.append(row)
    first = [r for r in rows if r["method"] == METHODS[0] and r["query"] == QUERIES[0]]
    row = {"method": "chance (random object)", "query": "-", "n": len(first),
           "all": chance(object_labels, [r["nyu40_class"] for r in first])}
    for c in classes:
        row[c] = chance(object_labels, [r["nyu40_class"] for r in first if r["target_class"] == c])
    out.append(row)
    return out


def plot(summary: list[dict], classes: list[str], out: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(11, 4))
    x = np.arange(len(classes) + 1)
    w = 0.8 / len(summary)
    for j, row in enumerate(summary):
        label = row["method"] if row["query"] == "-" else f"{row['method']}, {row['query']}"
        ax.bar(x + (j - (len(summary) - 1) / 2) * w, [row["all"]] + [row[c] for c in classes],
               width=w, label=label)
    ax.set_xticks(x, ["all"] + classes, rotation=20, ha="right")
    ax.set_ylabel("top-1 class accuracy (%)")
    ax.set_title("Nr3D utterances on ScanNet scene0000_00 (oracle NYU40 labels)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "grounding_nr3d.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--limit", type=int, default=None, help="first N utterances only")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    utterances = load_utterances(args.data / "nr3d_utterances.json")[:args.limit]
    table = raw_to_nyu40(args.data / "scannetv2-labels.combined.tsv")
    with herodb.open(args.out / "db") as db:
        t0 = time.perf_counter()
        db.ingest(str(args.data), scene=SCENE, format="scannet-pointcloud")
        ingest_s = time.perf_counter() - t0
        scene = db.scene(SCENE)
        labels = scene.table("objects").column("label").to_pylist()
        t0 = time.perf_counter()
        rows = evaluate(scene, utterances, lambda c: table.get(c, c))
        per_query_ms = 1000 * (time.perf_counter() - t0) / max(len(rows), 1)
    write_csv(args.out / "grounding_nr3d.csv", rows, FIELDS)
    classes = sorted({c for c, _ in utterances})
    summary = summarise(rows, labels)
    counts = Counter(labels)
    lines = ["# Grounding Nr3D utterances (ScanNet scene0000_00)", "",
             f"{len(utterances)} utterances; {len(labels)} built objects (point-cloud ingest, "
             "geometric/colour affinities), labels in the oracle-label setting (majority NYU40 "
             f"class of their ScanNet point labels); embedder {scene.stats.get('embedder')} over "
             "label captions. Success = top-1 object has the target's NYU40 class. Target "
             "classes -> NYU40: " + ", ".join(f"{c} -> {table.get(c, c)}" for c in classes) + ".",
             "", "Built objects per label: " + ", ".join(f"{k} {v}" for k, v in counts.most_common()),
             "", f"Ingest (store write included): {ingest_s:.1f} s "
             f"(stages: {', '.join(f'{k} {v:.1f}' for k, v in scene.stats['timings_s'].items())}); "
             f"mean time per grounding query: {per_query_ms:.0f} ms.",
             "", "Accuracy (%) per target class:", ""]
    lines += markdown_table(summary, [("method", "Method"), ("query", "Query"), ("n", "N"),
                                      ("all", "All")] + [(c, c) for c in classes])
    text = "\n".join(lines) + "\n"
    (args.out / "grounding_nr3d.md").write_text(text)
    print(text)
    plot(summary, classes, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
