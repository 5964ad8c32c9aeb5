"""Class-agnostic 3D instances on ScanNet scene0000_00 from a geometry-only point cloud.

    python bench/scannet_instances.py --out runs/scannet

The scene's reconstructed vertices (`scene0000_00_vert_all.npy`: x y z r g b, no labels) are
read as a plain `pointcloud` source, so the object stage sees geometry and colour only (no
oracle labels, no views). Scored against the ScanNet instance labels with the benchmark's
protocol (wall and floor excluded, instances under 100 points ignored):
- mask AP, AP50, AP25 (`ingest.instance_ap`);
- box AP25 / AP50: axis-aligned 3-D boxes of the predicted objects against the boxes of the
  GT instances, matched by 3-D IoU with the same precision/recall integration.
`--rotations 0,13,27,...` reruns it on the scene turned about the vertical axis and reports
the mean and standard deviation (the metric moves by several points with the voxel grid).
Writes DIR/scannet_instances.csv, DIR/scannet_instances.md, DIR/scannet_per_gt.csv (the best
predicted box of every GT instance, first rotation) and DIR/scannet_per_pred.csv (every scored
prediction by rank, with the GT instances its points come from: a sideways merge shows as two
large shares; first rotation).

`--houses 1,4,7` adds held-out scenes: those generated houses of the navigation benchmark (seed
0), fused at 160 x 120 from every 4th pose, with their views dropped so that the object stage
sees geometry only as on ScanNet; box AP25 / AP50 of their objects (>= 100 points) against the
houses' ground-truth objects, in DIR/houses_instances.csv and the same markdown file.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path[:0] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

from bench.report import markdown_table, write_csv  # noqa: E402
from ingest.api import build  # noqa: E402
from ingest.instance_ap import SCANNET_EXCLUDE, _ap, instance_ap, transfer_labels  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "scannet-scene0000_00"
MIN_POINTS = 100


def box_iou_3d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of axis-aligned boxes: `a` (N x 6), `b` (M x 6) as min xyz, max xyz -> N x M."""
    lo = np.maximum(a[:, None, :3], b[None, :, :3])
    hi = np.minimum(a[:, None, 3:], b[None, :, 3:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=2)
    vol = lambda x: np.prod(x[:, 3:] - x[:, :3], axis=1)  # noqa: E731
    return inter / np.maximum(vol(a)[:, None] + vol(b)[None, :] - inter, 1e-12)


def gt_boxes(xyz: np.ndarray, instance: np.ndarray, semantic: np.ndarray,
             with_ids: bool = False) -> Any:
    """GT boxes (M x 6) of the scored instances; with `with_ids`, (boxes, instance ids)."""
    keep = ~np.isin(semantic, SCANNET_EXCLUDE) & (instance > 0)
    boxes, ids = [], []
    for i in np.unique(instance[keep]):
        p = xyz[keep & (instance == i)]
        if len(p) >= MIN_POINTS:
            boxes.append(np.concatenate([p.min(axis=0), p.max(axis=0)]))
            ids.append(i)
    out = np.array(boxes).reshape(-1, 6)
    return (out, np.array(ids, dtype=np.int64)) if with_ids else out


def box_ap(gt: np.ndarray, pred: np.ndarray, scores: np.ndarray, th: float) -> float:
    iou = box_iou_3d(gt, pred) if len(gt) and len(pred) else np.zeros((len(gt), len(pred)))
    return _ap(iou, scores, np.zeros(len(pred)), th)


def rotated(vert: np.ndarray, degrees: float) -> np.ndarray:
    """The scene turned by `degrees` about the vertical axis (colours unchanged)."""
    a = np.radians(degrees)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    out = vert.copy()
    out[:, :3] = vert[:, :3].astype(np.float64) @ rot.T
    return out


def per_prediction(labels: np.ndarray, instance: np.ndarray, semantic: np.ndarray,
                   kept: list[int], scores: np.ndarray, iou: np.ndarray, ids: np.ndarray
                   ) -> list[dict]:
    """One row per scored prediction (`kept`: object indices, `labels` per point, `iou` GT x
    prediction), best score first: its box IoU with its best GT box, the two GT instances
    with the largest shares of its points (wall, floor and unlabelled points count as
    `structure_share`) and `top_cover`, the share of the first one's points it holds (under 1:
    that instance is split)."""
    rows = []
    structure = np.isin(semantic, SCANNET_EXCLUDE) | (instance <= 0)
    for rank, j in enumerate(np.argsort(-scores, kind="stable")):
        mine = labels == kept[j]
        counts = np.bincount(instance[mine & ~structure], minlength=1)
        top = np.argsort(-counts, kind="stable")[:2]
        share = counts[top] / max(int(mine.sum()), 1)
        best = int(iou[:, j].argmax()) if len(iou) else -1
        rows.append({"rank": rank + 1, "score": round(float(scores[j]), 3),
                     "points": int(mine.sum()),
                     "best_box_iou": round(float(iou[best, j]), 3) if best >= 0 else 0.0,
                     "best_gt": int(ids[best]) if best >= 0 else 0,
                     "top_gt": int(top[0]), "top_share": round(float(share[0]), 3),
                     "top_cover": round(float(counts[top[0]] / max(int((instance == top[0]).sum()),
                                                                   1)), 3),
                     "second_gt": int(top[1]) if len(top) > 1 and counts[top[1]] else 0,
                     "second_share": round(float(share[1]), 3) if len(top) > 1 else 0.0,
                     "structure_share": round(float((mine & structure).sum()
                                                    / max(int(mine.sum()), 1)), 3)})
    return rows


def evaluate(vert_path: Path, semantic: np.ndarray, instance: np.ndarray
             ) -> tuple[dict, list[dict], list[dict]]:
    """Ingest `vert_path` as a `pointcloud` source and score it: (the metrics row, one row
    per GT instance with its best-matching predicted box, one row per scored prediction)."""
    t0 = time.perf_counter()
    res = build(vert_path, format="pointcloud", config={"embed": {"embedder": "none"}})
    seconds = time.perf_counter() - t0
    xyz = np.load(vert_path)[:, :3].astype(np.float64)
    labels = res.objects.labels
    if len(res.cloud.xyz) != len(xyz) or not np.allclose(res.cloud.xyz, xyz, atol=1e-4):
        labels = transfer_labels(res.cloud.xyz, labels + 1, xyz, k=5) - 1
    mask = instance_ap(instance, semantic, labels + 1,
                       {k + 1: o.score for k, o in enumerate(res.objects.objects)})
    kept = [k for k, o in enumerate(res.objects.objects) if o.n_points >= MIN_POINTS]
    scored = [res.objects.objects[k] for k in kept]
    pred = np.array([np.concatenate([o.bbox_min, o.bbox_max]) for o in scored]).reshape(-1, 6)
    scores = np.array([o.score for o in scored])
    gt, ids = gt_boxes(xyz, instance, semantic, with_ids=True)
    row = {"points": len(xyz), "objects": len(res.objects.objects), "gt_instances": len(gt),
           "mask_ap": round(mask.ap, 4), "mask_ap50": round(mask.ap50, 4),
           "mask_ap25": round(mask.ap25, 4), "box_ap25": round(box_ap(gt, pred, scores, 0.25), 4),
           "box_ap50": round(box_ap(gt, pred, scores, 0.5), 4), "ingest_s": round(seconds, 1)}
    iou = box_iou_3d(gt, pred) if len(gt) and len(pred) else np.zeros((len(gt), 1))
    per_gt = []
    for g, i in enumerate(ids):
        j = int(iou[g].argmax())
        near = scored[j] if len(scored) else None
        per_gt.append({"instance": int(i), "nyu40": int(np.bincount(semantic[instance == i]).argmax()),
                       "points": int((instance == i).sum()), "best_box_iou": round(float(iou[g, j]), 3),
                       "pred_points": near.n_points if near else 0,
                       "pred_score": round(near.score, 3) if near else 0.0,
                       "gt_extent": " ".join(f"{v:.2f}" for v in gt[g, 3:] - gt[g, :3]),
                       "pred_extent": " ".join(f"{v:.2f}" for v in pred[j, 3:] - pred[j, :3])
                       if near else ""})
    return row, per_gt, per_prediction(labels, instance, semantic, kept, scores, iou, ids)


def evaluate_house(number: int) -> dict:
    """Box AP of the geometry-only objects of generated house `number` (1-based, seed 0)."""
    from bench.navigation import house_for
    from ingest.fusion import FusedCloud
    from ingest.objects import build_objects
    from ingest.sources.synthetic.source import SyntheticSource

    category, house = house_for(number - 1, 0)
    cloud = build(SyntheticSource(house, width=160, height=120, stride=4),
                  config={"embed": {"embedder": "none"}}).cloud
    res = build_objects(FusedCloud(xyz=cloud.xyz, rgb=cloud.rgb, normals=cloud.normals))
    assert cloud.instance is not None
    gt = []
    for obj in house.objects:
        p = cloud.xyz[cloud.instance == obj.instance_id]
        if len(p) >= MIN_POINTS:
            gt.append(np.concatenate([p.min(axis=0), p.max(axis=0)]))
    scored = [o for o in res.objects if o.n_points >= MIN_POINTS]
    pred = np.array([np.concatenate([o.bbox_min, o.bbox_max]) for o in scored]).reshape(-1, 6)
    scores = np.array([o.score for o in scored])
    boxes = np.array(gt).reshape(-1, 6)
    return {"house": number, "category": category, "points": len(cloud.xyz),
            "objects": len(res.objects), "gt_objects": len(boxes),
            "box_ap25": round(box_ap(boxes, pred, scores, 0.25), 4),
            "box_ap50": round(box_ap(boxes, pred, scores, 0.5), 4)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--rotations", default="0",
                    help="comma-separated degrees about the vertical axis; each is one run "
                         "(the voxel grid meets the scene differently), reported with their "
                         "mean and standard deviation: the metric's noise")
    ap.add_argument("--houses", default="",
                    help="comma-separated generated house numbers (seed 0) also scored, "
                         "geometry only (held-out scenes)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    vert_path = args.data / "scene0000_00_vert_all.npy"
    semantic = np.load(args.data / "scene0000_00_sem_label_all.npy").astype(np.int64)
    instance = np.load(args.data / "scene0000_00_ins_label_all.npy").astype(np.int64)
    angles = [float(a) for a in args.rotations.split(",")]
    rows: list[dict] = []
    vert = np.load(vert_path)
    with tempfile.TemporaryDirectory() as tmp:
        for angle in angles:
            path = vert_path if angle == 0 else Path(tmp) / f"rotated_{angle:g}.npy"
            if angle != 0:
                np.save(path, rotated(vert, angle))
            row, per_gt, per_pred = evaluate(path, semantic, instance)
            rows.append({"scene": "scene0000_00", "source_format": "pointcloud",
                         "rotation_deg": angle, **row})
            if angle == angles[0]:
                write_csv(args.out / "scannet_per_gt.csv", per_gt, tuple(per_gt[0]))
                if per_pred:
                    write_csv(args.out / "scannet_per_pred.csv", per_pred, tuple(per_pred[0]))
    metrics = ("mask_ap", "mask_ap50", "mask_ap25", "box_ap25", "box_ap50")
    table = list(rows)
    if len(rows) > 1:
        for name, fn in (("mean", np.mean), ("std", np.std)):
            table.append({"scene": name, **{m: round(float(fn([r[m] for r in rows])), 4)
                                            for m in metrics}})
    write_csv(args.out / "scannet_instances.csv", rows, tuple(rows[0]))
    lines = ["# Class-agnostic instances, ScanNet scene0000_00 (geometry-only point cloud)", "",
             "Source format `pointcloud` (x y z r g b, no labels, no views): geometric "
             "affinities only. Wall and floor excluded, GT instances under 100 points ignored "
             "(ScanNet protocol). Box AP: axis-aligned 3-D boxes, 3-D IoU. Goal: box AP25 >= "
             "0.5, AP50 >= 0.3. Rotations about the vertical axis rerun the whole ingest on the "
             "turned scene; their spread is the metric's noise. Per-GT best boxes (first "
             "rotation): scannet_per_gt.csv; per prediction: scannet_per_pred.csv.", ""]
    lines += markdown_table(table, tuple((k, k) for k in rows[0]), digits=3)
    if args.houses:
        houses = [evaluate_house(int(n)) for n in args.houses.split(",")]
        write_csv(args.out / "houses_instances.csv", houses, tuple(houses[0]))
        houses.append({"house": "mean", **{m: round(float(np.mean([h[m] for h in houses])), 4)
                                           for m in ("box_ap25", "box_ap50")}})
        lines += ["", "## Held-out: generated houses (seed 0, geometry only, views dropped)", ""]
        lines += markdown_table(houses, tuple((k, k) for k in houses[0]), digits=3)
    text = "\n".join(lines) + "\n"
    (args.out / "scannet_instances.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
