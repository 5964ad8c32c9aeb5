"""Class-agnostic 3D instances on ScanNet scene0000_00 from a geometry-only point cloud.

    python bench/scannet_instances.py --out runs/scannet

The scene's reconstructed vertices (`scene0000_00_vert_all.npy`: x y z r g b, no labels) are
read as a plain `pointcloud` source, so the object stage sees geometry and colour only (no
oracle labels, no views). Scored against the ScanNet instance labels with the benchmark's
protocol (wall and floor excluded, instances under 100 points ignored):
- mask AP, AP50, AP25 (`ingest.instance_ap`);
- box AP25 / AP50: axis-aligned 3-D boxes of the predicted objects against the boxes of the
  GT instances, matched by 3-D IoU with the same precision/recall integration.
Writes DIR/scannet_instances.csv and DIR/scannet_instances.md.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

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


def gt_boxes(xyz: np.ndarray, instance: np.ndarray, semantic: np.ndarray) -> np.ndarray:
    keep = ~np.isin(semantic, SCANNET_EXCLUDE) & (instance > 0)
    boxes = []
    for i in np.unique(instance[keep]):
        p = xyz[keep & (instance == i)]
        if len(p) >= MIN_POINTS:
            boxes.append(np.concatenate([p.min(axis=0), p.max(axis=0)]))
    return np.array(boxes).reshape(-1, 6)


def box_ap(gt: np.ndarray, pred: np.ndarray, scores: np.ndarray, th: float) -> float:
    iou = box_iou_3d(gt, pred) if len(gt) and len(pred) else np.zeros((len(gt), len(pred)))
    return _ap(iou, scores, np.zeros(len(pred)), th)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=DATA)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    vert = args.data / "scene0000_00_vert_all.npy"
    semantic = np.load(args.data / "scene0000_00_sem_label_all.npy").astype(np.int64)
    instance = np.load(args.data / "scene0000_00_ins_label_all.npy").astype(np.int64)
    t0 = time.perf_counter()
    res = build(vert, format="pointcloud", config={"embed": {"embedder": "none"}})
    seconds = time.perf_counter() - t0
    xyz = np.load(vert)[:, :3].astype(np.float64)
    labels = res.objects.labels
    if len(res.cloud.xyz) != len(xyz) or not np.allclose(res.cloud.xyz, xyz, atol=1e-4):
        labels = transfer_labels(res.cloud.xyz, labels + 1, xyz, k=5) - 1
    mask = instance_ap(instance, semantic, labels + 1,
                       {k + 1: o.score for k, o in enumerate(res.objects.objects)})
    pred = np.array([np.concatenate([o.bbox_min, o.bbox_max]) for o in res.objects.objects
                     if o.n_points >= MIN_POINTS]).reshape(-1, 6)
    scores = np.array([o.score for o in res.objects.objects if o.n_points >= MIN_POINTS])
    gt = gt_boxes(xyz, instance, semantic)
    row = {"scene": "scene0000_00", "source_format": "pointcloud", "points": len(xyz),
           "objects": len(res.objects.objects), "gt_instances": len(gt),
           "mask_ap": round(mask.ap, 4), "mask_ap50": round(mask.ap50, 4),
           "mask_ap25": round(mask.ap25, 4), "box_ap25": round(box_ap(gt, pred, scores, 0.25), 4),
           "box_ap50": round(box_ap(gt, pred, scores, 0.5), 4), "ingest_s": round(seconds, 1)}
    write_csv(args.out / "scannet_instances.csv", [row], tuple(row))
    lines = ["# Class-agnostic instances, ScanNet scene0000_00 (geometry-only point cloud)", "",
             "Source format `pointcloud` (x y z r g b, no labels, no views): geometric "
             "affinities only. Wall and floor excluded, GT instances under 100 points ignored "
             "(ScanNet protocol). Box AP: axis-aligned 3-D boxes, 3-D IoU. Goal: box AP25 >= "
             "0.5, AP50 >= 0.3.", ""]
    lines += markdown_table([row], tuple((k, k) for k in row), digits=3)
    text = "\n".join(lines) + "\n"
    (args.out / "scannet_instances.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
