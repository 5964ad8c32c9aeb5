"""Movable-obstacle recognition (the paper's Traversability Update ablation, appendix table).

    python bench/recognition.py --houses 4 --seed 0 --out runs/recognition

For each procedural house (`bench.navigation.house_for`, categories interleaved so that a few
houses cover non-blocking, blocking and mixed): render its scan (by default as the navigation
benchmark does: 320 x 240, every 2nd pose), build the scene from the frames
(`ingest.api.build`, oracle labels: the renderer's category channel voted onto built objects),
take the candidate obstacles the ingest found (built objects near the free-space skeleton) and
run the planner's traversability update on them under each variant:

    random               every candidate movable with probability 1/2 (seeded, mean of draws)
    EF (K-shell / detour) efficiency filtering only (HERO KS^IF rank share, or the exact mean
                          detour saving), every kept candidate taken as movable
    SF (text)            semantic filtering only: every candidate that joins the graph goes to
                          the verifier
    EF + SF              both (the paper's method)
    EF + SF passable     what the ingest joins as interactive nodes: the kept candidates with
                          P(movable) >= navigation.min_movable_probability (the planner prices
                          each at its interaction cost / P)

Truth: a built candidate is truly movable when it matches (top-down box IoU >= 0.25) a ground-
truth object whose `movable` flag is set; unmatched candidates (wall fragments, clutter) are not.
Only a house whose ingest found no candidate at all falls back to ground-truth candidates (GT
objects near the skeleton of the GT free space, GT graph); such houses are pooled apart.
Recognition accuracy (RA) = share of predicted movable obstacles that are truly movable;
calls = verifier invocations.

The semantic verifier is the ingest's offline default, `ingest.navigation.TextVerifier`: the
MiniLM text embedder scores the candidate's caption against general descriptions of movable
and fixed things. It knows nothing of the generator's names, so it can be fooled (a "storage
box" look-alike reads as movable). Its own accuracy on every candidate (verified directly, not
only what EF keeps) is reported beside the variants, overall and per ground-truth label.
Writes DIR/recognition.csv, DIR/recognition_candidates.csv (one row per candidate: label, the
GT object it is, truth, the verifier's score, each variant's verdict), DIR/recognition.md and
DIR/recognition.png.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402
from skimage.morphology import disk  # noqa: E402

from bench.matching import box_iou, match_boxes  # noqa: E402
from bench.navigation import RenderOptions, house_for  # noqa: E402
from bench.report import markdown_table, pyplot, write_csv  # noqa: E402
from ingest.api import build  # noqa: E402
from ingest.config import NavigationConfig  # noqa: E402
from ingest.navigation import (FloorArea, TextVerifier, _candidate,  # noqa: E402
                               candidate_objects)
from ingest.sources.synthetic import free_space  # noqa: E402
from ingest.sources.synthetic.ground_truth import NAV_HEIGHT, grid  # noqa: E402
from ingest.sources.synthetic.model import House  # noqa: E402
from ingest.sources.synthetic.source import SyntheticSource  # noqa: E402
from planner.navgraph import NavGraph  # noqa: E402
from planner.traversability import Candidate, traversability_update  # noqa: E402
from planner.voronoi import voronoi_graph  # noqa: E402

# name, efficiency measure, semantic filtering (True: the verdict P >= threshold; "passable":
# what the ingest makes an interactive node, P >= navigation.min_movable_probability)
VARIANTS = (("random", None, False), ("EF (K-shell)", "kshell", False),
            ("EF (detour)", "detour", False), ("SF (text)", None, True),
            ("EF (K-shell) + SF", "kshell", True), ("EF (detour) + SF", "detour", True),
            ("EF (K-shell) + SF passable", "kshell", "passable"))
RANDOM_DRAWS = 200
HOUSE_ORDER = (0, 3, 6, 1, 4, 7, 2, 5)      # house_for indices: nb, blocking, mixed, ...
MATCH_IOU = 0.25
FIELDS = ("house", "category", "candidates_from", "built_found", "variant", "candidates",
          "truly_movable", "predicted", "correct", "ra", "recall", "calls")


@dataclass
class FloorCase:
    """What the traversability update runs on for one floor."""

    graph: NavGraph                  # free waypoints only
    navigable: np.ndarray
    resolution: float
    origin: tuple[float, float]
    candidates: list[Candidate]
    truth: np.ndarray                # bool per candidate: truly movable
    matched: list[str]               # per candidate: label of the GT object it is ("" = none)


@dataclass
class Score:
    predicted: float                 # mean number predicted movable (over draws)
    correct: float                   # mean number of those truly movable
    ra: float                        # recognition accuracy in %, NaN when nothing is predicted
    recall: float                    # share (%) of truly movable candidates predicted


def recognition_accuracy(predicted: np.ndarray, truth: np.ndarray) -> Score:
    """`predicted`: D x N bool (D draws, or 1 row) of movable verdicts on N candidates whose
    truth is `truth` (N bool). RA is averaged over the draws that predict anything."""
    p = np.atleast_2d(np.asarray(predicted, bool))
    t = np.asarray(truth, bool)
    n_pred, n_ok = p.sum(axis=1), (p & t).sum(axis=1)
    some = n_pred > 0
    ra = float(np.mean(n_ok[some] / n_pred[some]) * 100) if some.any() else float("nan")
    recall = float(np.mean(n_ok) / t.sum() * 100) if t.any() else float("nan")
    return Score(float(n_pred.mean()), float(n_ok.mean()), ra, recall)


# --- candidate sets --------------------------------------------------------------------------

def built_cases(house: House, render: dict
                ) -> tuple[list[FloorCase], set[int], dict[str, float], list[str]]:
    """Cases from the ingest's own candidates, the GT movable obstacles they match, the ingest's
    stage timings (s) and the movable obstacles missed (`_missed`)."""
    res = build(SyntheticSource(house, **render),
                config={"navigation": {"verifier": "none", "efficiency": "none"}})
    truth_objs = house.objects
    boxes = [(o.bbox_min[0], o.bbox_min[1], o.bbox_max[0], o.bbox_max[1]) for o in truth_objs]
    cases, found = [], set()
    for nav in res.navigation:
        if not nav.candidates:
            continue
        layout, floor = res.layouts[nav.floor], res.floors[nav.floor]
        segs = [res.objects.objects[k] for k in nav.candidates]
        match = match_boxes([(s.bbox_min[0], s.bbox_min[1], s.bbox_max[0], s.bbox_max[1])
                             for s in segs], boxes, MATCH_IOU)
        truth = np.array([m is not None and truth_objs[m].movable for m in match], bool)
        found |= {truth_objs[m].instance_id for m, ok in zip(match, truth) if ok}
        # as the ingest built them: footprints padded by the robot radius and one cell
        pad = NavigationConfig().robot_radius + layout.grid.resolution
        cands = [_candidate(res.cloud, s, k, floor, nav.floor, pad)
                 for s, k in zip(segs, nav.candidates)]
        graph = nav.graph.subgraph(nav.graph.kind == "free")
        cases.append(FloorCase(graph, nav.area.navigable, layout.grid.resolution,
                               tuple(layout.grid.origin), cands, truth,
                               ["" if m is None else truth_objs[m].label for m in match]))
    return cases, found, res.timings, _missed(res, house, found)


def _missed(res, house: House, found: set[int]) -> list[str]:
    """For each movable obstacle the candidates missed: its label and the best top-down IoU of
    any built object with it (low: not segmented as one object; high: not a candidate)."""
    segs = [(s.bbox_min[0], s.bbox_min[1], s.bbox_max[0], s.bbox_max[1]) for s in res.objects.objects]
    out = []
    for o in house.movable_obstacles:
        if o.instance_id not in found:
            box = (o.bbox_min[0], o.bbox_min[1], o.bbox_max[0], o.bbox_max[1])
            out.append(f"{o.label} {max((box_iou(box, s) for s in segs), default=0.0):.2f}")
    return out


def truth_cases(house: House) -> list[FloorCase]:
    """Cases from the ground truth: GT free space and graph, GT objects near its skeleton."""
    cfg = NavigationConfig()
    g = grid(house)
    cases = []
    for floor in house.floors:
        space = free_space(house, floor.level)
        objs = [o for o in house.objects
                if o.floor == floor.level and o.bbox_min[2] < floor.z + NAV_HEIGHT]
        cells = {}
        for k, o in enumerate(objs):
            mask = np.zeros(g.shape, bool)
            g.fill_object(mask, o)
            cells[k] = mask
        union = np.any(list(cells.values()), axis=0) if cells else np.zeros(g.shape, bool)
        robot = disk(max(1, round(space.radius / space.resolution)))
        open_area = space.mask | ndimage.binary_dilation(union, robot)
        area = FloorArea(space.mask, np.zeros(g.shape, np.uint8), open_area, cells)
        chosen = candidate_objects(area, space.resolution, cfg.candidate_distance)
        if not chosen:
            continue
        graph = voronoi_graph(space.mask, space.resolution, space.origin, z=floor.z,
                              floor=floor.level, spacing=cfg.waypoint_spacing, min_spur=cfg.min_branch)
        pad = space.radius + space.resolution        # as the ingest pads built footprints
        cands = [Candidate(objs[k].instance_id,
                           np.array([*objs[k].centroid[:2], floor.z]),
                           np.array([(objs[k].bbox_max[0] - objs[k].bbox_min[0]) / 2,
                                     (objs[k].bbox_max[1] - objs[k].bbox_min[1]) / 2]) + pad,
                           objs[k].label, floor=floor.level) for k in chosen]
        cases.append(FloorCase(graph, space.mask, space.resolution, space.origin, cands,
                               np.array([objs[k].movable for k in chosen], bool),
                               [objs[k].label for k in chosen]))
    return cases


# --- variants --------------------------------------------------------------------------------

_VERIFIER: list[TextVerifier] = []


def verifier() -> TextVerifier:
    """The ingest's offline default verifier, built once (its scores cache repeated captions)."""
    if not _VERIFIER:
        _VERIFIER.append(TextVerifier())
    return _VERIFIER[0]


def run_variant(case: FloorCase, efficiency: str | None, semantic: bool | str,
                rng: np.random.Generator | None = None) -> tuple[np.ndarray, int]:
    """(D x N movable verdicts, verifier calls) of one variant on one floor."""
    n = len(case.candidates)
    if efficiency is None and not semantic:
        return (rng or np.random.default_rng(0)).random((RANDOM_DRAWS, n)) < 0.5, 0
    v = verifier() if semantic else None
    before = v.calls if v else 0
    out = traversability_update(case.graph, case.candidates, case.navigable, case.resolution,
                                case.origin, verifier=v, efficiency=efficiency,
                                join_radius=NavigationConfig().join_radius,
                                min_probability=NavigationConfig().min_movable_probability
                                if semantic == "passable" else None)
    assert out.verifier_calls == (v.calls - before if v else 0)
    return (out.passable if semantic == "passable" else out.confirmed)[None, :], out.verifier_calls


def verifier_accuracy(labels: list[str], scores: np.ndarray, truth: np.ndarray,
                      threshold: float | None = None) -> dict:
    """The verifier's own verdicts (score >= `threshold`, default its own) on every candidate
    against truth."""
    pred = np.asarray(scores) >= (verifier().threshold if threshold is None else threshold)
    t = np.asarray(truth, bool)
    tp, fp = int((pred & t).sum()), int((pred & ~t).sum())
    fn, tn = int((~pred & t).sum()), int((~pred & ~t).sum())
    n = len(t)
    return {"candidates": n, "tp": tp, "fp": fp, "fn": fn, "tn": tn,
            "accuracy": 100.0 * (tp + tn) / n if n else float("nan"),
            "precision": 100.0 * tp / (tp + fp) if tp + fp else float("nan"),
            "recall": 100.0 * tp / (tp + fn) if tp + fn else float("nan")}


def study_house(index: int, seed: int, render: dict) -> tuple[list[dict], dict]:
    category, house = house_for(index, seed)
    cases, found, timings, missed = built_cases(house, render)
    source = "built"
    if not any(c.candidates for c in cases):
        cases, source = truth_cases(house), "ground truth"
    rng = np.random.default_rng([seed, index])
    rows = []
    truth = np.concatenate([c.truth for c in cases]) if cases else np.zeros(0, bool)
    for name, efficiency, semantic in VARIANTS:
        verdicts, calls = [], 0
        for case in cases:
            v, c = run_variant(case, efficiency, semantic, rng)
            verdicts.append(v)
            calls += c
        pred = np.concatenate(verdicts, axis=1) if verdicts else np.zeros((1, 0), bool)
        rows.append(dict(house=index + 1, category=category, candidates_from=source,
                         built_found=f"{len(found)}/{len(house.movable_obstacles)}", variant=name,
                         n=len(truth), calls=calls, pred=pred, truth=truth))
    info = dict(house=index + 1, candidates=_candidate_rows(index + 1, source, cases, rows),
                frames=len(SyntheticSource(house, **render)), ingest_s=sum(timings.values()),
                timings=timings, missed=missed)
    return rows, info


def _candidate_rows(house: int, source: str, cases: list[FloorCase], rows: list[dict]
                    ) -> list[dict]:
    """One row per candidate: its label, the GT object it is, truth, and each variant's verdict
    (random: share of draws)."""
    out = [dict(house=house, candidates_from=source, label=c.label, gt_label=m, truly_movable=int(t),
                verifier_score=round(verifier().score(c), 4))
           for case in cases for c, m, t in zip(case.candidates, case.matched, case.truth)]
    for r in rows:
        for row, v in zip(out, r["pred"].mean(axis=0)):
            row[r["variant"]] = round(float(v), 3)
    return out


def finish(row: dict) -> dict:
    s = recognition_accuracy(row["pred"], row["truth"])
    keys = ("house", "category", "candidates_from", "built_found", "variant", "calls")
    return {**{k: row[k] for k in keys if k in row},
            "candidates": row["n"], "truly_movable": int(row["truth"].sum()),
            "predicted": round(s.predicted, 2), "correct": round(s.correct, 2), "ra": s.ra,
            "recall": s.recall}


def pooled(rows: list[dict]) -> list[dict]:
    """One row per variant and candidate source over all houses (random: draws aligned across
    houses); built and ground-truth candidates are never pooled together."""
    out = []
    for name, source in [(n, src) for src in sorted({r["candidates_from"] for r in rows})
                         for n, _, _ in VARIANTS]:
        mine = [r for r in rows if r["variant"] == name and r["candidates_from"] == source]
        d = max(r["pred"].shape[0] for r in mine)
        pred = np.concatenate([np.broadcast_to(r["pred"], (d, r["pred"].shape[1])) for r in mine], axis=1)
        truth = np.concatenate([r["truth"] for r in mine])
        src = sorted({r["candidates_from"] for r in mine})
        out.append(finish(dict(house="all", category="all", candidates_from="/".join(src),
                               variant=name, n=len(truth), calls=sum(r["calls"] for r in mine),
                               pred=pred, truth=truth)))
    return out


def plot(total: list[dict], out: Path) -> None:
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8))
    names = [r["variant"] for r in total]
    x = np.arange(len(names))
    a.bar(x - 0.2, [np.nan_to_num(r["ra"]) for r in total], width=0.4, label="RA")
    a.bar(x + 0.2, [np.nan_to_num(r["recall"]) for r in total], width=0.4, label="recall")
    a.set_ylabel("%")
    a.legend(fontsize=8)
    b.bar(x, [r["calls"] for r in total], color="tab:gray")
    b.set_ylabel("verifier calls")
    for ax in (a, b):
        ax.set_xticks(x, names, rotation=25, ha="right", fontsize=8)
    a.set_title("recognition accuracy and recall (all houses)")
    b.set_title("semantic verifier calls")
    fig.tight_layout()
    fig.savefig(out / "recognition.png", dpi=110)
    plt.close(fig)


def verifier_section(cand_rows: list[dict]) -> list[str]:
    """Markdown: the verifier's confusion counts per candidate source, as a verdict (P >= its
    threshold) and as what the planner may try (P >= the ingest's min_movable_probability),
    then per GT label."""
    passable = NavigationConfig().min_movable_probability
    rules = ((f"verdict (P >= {verifier().threshold:g})", verifier().threshold),
             (f"passable (P >= {passable:g})", passable))
    out = ["| Candidates | Rule | # Cand. | TP | FP | FN | TN | Accuracy (%) | Precision (%) | "
           "Recall (%) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for src in sorted({c["candidates_from"] for c in cand_rows}):
        mine = [c for c in cand_rows if c["candidates_from"] == src]
        for rule, thr in rules:
            a = verifier_accuracy([c["label"] for c in mine],
                                  np.array([c["verifier_score"] for c in mine]),
                                  np.array([c["truly_movable"] for c in mine], bool), thr)
            out.append(f"| {src} | {rule} | {a['candidates']} | {a['tp']} | {a['fp']} | "
                       f"{a['fn']} | {a['tn']} | {a['accuracy']:.1f} | {a['precision']:.1f} | "
                       f"{a['recall']:.1f} |")
    out += ["", "| GT object | # Cand. | Truly movable | Mean P(movable) | Judged movable | "
            "Passable |", "|---|---|---|---|---|---|"]
    for gt in sorted({c["gt_label"] for c in cand_rows}):
        mine = [c for c in cand_rows if c["gt_label"] == gt]
        out.append(f"| {gt or '(no GT object)'} | {len(mine)} | "
                   f"{sum(c['truly_movable'] for c in mine)} | "
                   f"{np.mean([c['verifier_score'] for c in mine]):.2f} | "
                   f"{sum(c['verifier_score'] >= verifier().threshold for c in mine)} | "
                   f"{sum(c['verifier_score'] >= passable for c in mine)} |")
    return out


COLUMNS = (("house", "House"), ("category", "Category"), ("candidates_from", "Candidates"),
           ("built_found", "Built found movable"),
           ("variant", "Variant"), ("candidates", "# Cand."), ("truly_movable", "# Movable"),
           ("predicted", "# Pred."), ("correct", "# Correct"), ("ra", "RA (%)"),
           ("recall", "Recall (%)"), ("calls", "# Calls"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--houses", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    # defaults: the navigation benchmark's rendering (bench.navigation.RenderOptions)
    ap.add_argument("--width", type=int, default=RenderOptions.width)
    ap.add_argument("--height", type=int, default=RenderOptions.height)
    ap.add_argument("--stride", type=int, default=RenderOptions.stride)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    render = dict(width=args.width, height=args.height, stride=args.stride)
    raw, infos = [], []
    for index in HOUSE_ORDER[:args.houses]:
        t0 = time.perf_counter()
        house_rows, info = study_house(index, args.seed, render)
        raw += house_rows
        infos.append(info)
        print(f"house {index + 1}: {time.perf_counter() - t0:.0f} s", flush=True)
    rows = [finish(r) for r in raw]
    total = pooled(raw)
    write_csv(args.out / "recognition.csv", rows + total, FIELDS)
    cand_rows = [c for i in infos for c in i["candidates"]]
    write_csv(args.out / "recognition_candidates.csv", cand_rows,
              ("house", "candidates_from", "label", "gt_label", "truly_movable",
               "verifier_score") + tuple(name for name, _, _ in VARIANTS))
    lines = ["# Movable-obstacle recognition (Traversability Update ablation)", "",
             f"{args.houses} procedural houses (seed {args.seed}), frames {args.width}x"
             f"{args.height}, pose stride {args.stride}. Candidates: 'built' = the ingest's "
             "candidate obstacles (built objects near the free-space skeleton), truth from the "
             f"GT object they overlap (top-down IoU >= {MATCH_IOU}); 'ground truth' = GT objects "
             "near the GT skeleton (fallback when the built set misses over half the movable "
             "obstacles; only for a house with no built candidate, pooled apart). Semantic filter: "
             "the offline default TextVerifier (MiniLM, caption vs general movable / fixed "
             "descriptions; no VLM offline). "
             f"Random: each candidate movable with p = 1/2, mean of {RANDOM_DRAWS} seeded draws. "
             "Paper (HM3D scene 3, Gemini): random 3.92, EF 14.71, SF 17.24 (121 calls), "
             "EF+SF 41.67 (34 calls).", "", "## All houses", ""]
    lines += markdown_table(total, COLUMNS)
    lines += ["", "## The verifier's own accuracy (every candidate verified directly)", ""]
    lines += verifier_section(cand_rows)
    lines += ["", "## Per house", ""] + markdown_table(rows, COLUMNS)
    lines += ["", "Ingest (build from frames, all stages) per house: " + "; ".join(
        f"house {i['house']}: {i['frames']} frames, {i['ingest_s']:.1f} s ("
        + ", ".join(f"{k} {v:.1f}" for k, v in i["timings"].items()) + ")" for i in infos)]
    lines += ["", "Movable obstacles the built candidates missed (label, best top-down IoU of any "
              "built object): " + "; ".join(f"house {i['house']}: {', '.join(i['missed']) or 'none'}"
                                           for i in infos)]
    text = "\n".join(lines) + "\n"
    (args.out / "recognition.md").write_text(text)
    print(text)
    plot(total, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
