"""Class-agnostic 3D instance-segmentation AP, ScanNet benchmark style (the paper's protocol,
appendix 6).

- Ground truth: instance ids on the GT points; points whose semantic id is in `exclude`
  (ScanNet NYU40: 0 unannotated, 1 wall, 2 floor) are removed from evaluation altogether, both
  from GT and from predicted masks.
- Predictions living on another point set (e.g. a voxelised cloud) are moved to the GT points by
  a k-NN (k = 5) majority vote (`transfer_labels`).
- AP per IoU threshold follows ScanNet's `evaluate_semantic_instance.py`: a GT instance is matched
  by its best-scoring prediction with IoU above the threshold; extra matches are false positives;
  an unmatched prediction is a false positive unless most of it lies on ignored (too small) GT
  instances; GT instances under `min_region_size` points are ignored. AP@[.5:.95] averages the
  thresholds 0.50, 0.55, ..., 0.95.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from herodb.errors import InvalidArgument

SCANNET_EXCLUDE = (0, 1, 2)   # NYU40 ids: unannotated, wall, floor


@dataclass
class APResult:
    ap: float        # mean over IoU 0.50:0.05:0.95
    ap50: float
    ap25: float
    n_gt: int        # GT instances evaluated
    n_pred: int      # predicted instances evaluated

    def as_dict(self) -> dict[str, float]:
        return {"AP": self.ap, "AP50": self.ap50, "AP25": self.ap25,
                "n_gt": self.n_gt, "n_pred": self.n_pred}


def transfer_labels(src_xyz: np.ndarray, src_labels: np.ndarray, dst_xyz: np.ndarray,
                    k: int = 5) -> np.ndarray:
    """Label of each `dst` point by majority vote of its k nearest `src` points."""
    if len(src_xyz) != len(src_labels):
        raise InvalidArgument(f"{len(src_xyz)} points but {len(src_labels)} labels",
                              field="src_labels")
    k = min(k, len(src_xyz))
    idx = cKDTree(src_xyz).query(dst_xyz, k=k)[1].reshape(len(dst_xyz), k)
    votes = np.asarray(src_labels)[idx]
    values, inverse = np.unique(votes, return_inverse=True)
    inverse = inverse.reshape(votes.shape)
    counts = sp.coo_matrix((np.ones(votes.size), (np.repeat(np.arange(len(dst_xyz)), k),
                                                  inverse.ravel())),
                           shape=(len(dst_xyz), len(values))).tocsr()
    # ties go to the nearest neighbour's label: give it a fractional bonus
    counts = counts + sp.coo_matrix((np.full(len(dst_xyz), 0.5), (np.arange(len(dst_xyz)),
                                                                  inverse[:, 0])),
                                    shape=counts.shape).tocsr()
    return values[np.asarray(counts.argmax(axis=1)).ravel()]


def instance_ap(gt_instance: np.ndarray, gt_semantic: np.ndarray | None,
                pred_instance: np.ndarray, pred_scores: dict[int, float] | None = None, *,
                exclude: tuple[int, ...] = SCANNET_EXCLUDE,
                min_region_size: int = 100) -> APResult:
    """AP of predicted instance ids `pred_instance` (per GT point, 0 = none) against
    `gt_instance` (0 = none). `pred_scores` maps a predicted id to its confidence (default 1)."""
    gt_instance = np.asarray(gt_instance)
    pred_instance = np.asarray(pred_instance)
    if gt_instance.shape != pred_instance.shape:
        raise InvalidArgument(f"{len(pred_instance)} predicted labels for {len(gt_instance)} GT "
                              "points; transfer them first", field="pred_instance")
    keep = np.ones(len(gt_instance), dtype=bool)
    if gt_semantic is not None:
        keep &= ~np.isin(gt_semantic, exclude)
    gt, pred = gt_instance[keep], pred_instance[keep]
    gt_ids, gt_idx = np.unique(gt, return_inverse=True)
    pr_ids, pr_idx = np.unique(pred, return_inverse=True)
    inter = sp.coo_matrix((np.ones(len(gt)), (gt_idx.ravel(), pr_idx.ravel())),
                          shape=(len(gt_ids), len(pr_ids))).toarray()
    gt_size, pr_size = inter.sum(axis=1), inter.sum(axis=0)
    g_sel, p_sel = gt_ids != 0, pr_ids != 0
    ignored_gt = g_sel & (gt_size < min_region_size)
    p_sel &= pr_size >= min_region_size
    scores = np.array([1.0 if pred_scores is None else float(pred_scores.get(int(i), 1.0))
                       for i in pr_ids])
    iou = inter / np.maximum(gt_size[:, None] + pr_size[None, :] - inter, 1)
    ignore_share = inter[ignored_gt].sum(axis=0) / np.maximum(pr_size, 1)
    eval_gt = np.flatnonzero(g_sel & ~ignored_gt)
    eval_pr = np.flatnonzero(p_sel)

    def ap_at(th: float) -> float:
        return _ap(iou[np.ix_(eval_gt, eval_pr)], scores[eval_pr], ignore_share[eval_pr], th)

    aps = [ap_at(t) for t in np.arange(0.5, 0.951, 0.05)]
    return APResult(ap=float(np.mean(aps)), ap50=aps[0], ap25=ap_at(0.25),
                    n_gt=len(eval_gt), n_pred=len(eval_pr))


def _ap(iou: np.ndarray, scores: np.ndarray, ignore_share: np.ndarray, th: float) -> float:
    """ScanNet's matching and precision/recall integration for one IoU threshold.
    `iou` is (GT, predictions)."""
    n_gt = iou.shape[0]
    if n_gt == 0:
        return float("nan")
    y_true, y_score = [], []
    used = np.zeros(iou.shape[1], dtype=bool)
    hard_fn = 0
    for g in range(n_gt):
        cands = [p for p in np.flatnonzero(iou[g] > th) if not used[p]]
        if not cands:
            hard_fn += 1
            continue
        cands.sort(key=lambda p: -scores[p])
        used[cands[0]] = True
        y_true.append(1)
        y_score.append(scores[cands[0]])
        for p in cands[1:]:   # a second match of one GT is a false positive
            y_true.append(0)
            y_score.append(scores[p])
    for p in range(iou.shape[1]):
        if not (iou[:, p] > th).any() and ignore_share[p] <= th:
            y_true.append(0)
            y_score.append(scores[p])
    if not y_true:
        return 0.0
    order = np.argsort(y_score, kind="stable")
    y_true_s = np.asarray(y_true)[order]
    y_score_s = np.asarray(y_score)[order]
    cumsum = np.cumsum(y_true_s)
    _, unique_idx = np.unique(y_score_s, return_index=True)
    n_ex, n_true = len(y_score_s), cumsum[-1]
    cumsum = np.append(cumsum, 0)
    precision = np.zeros(len(unique_idx) + 1)
    recall = np.zeros(len(unique_idx) + 1)
    for r, i in enumerate(unique_idx):
        before = cumsum[i - 1]          # positives scored below this threshold (cumsum[-1] = 0)
        tp = n_true - before
        fp = n_ex - i - tp
        fn = before + hard_fn
        precision[r] = tp / (tp + fp)
        recall[r] = tp / (tp + fn) if tp + fn else 0.0
    precision[-1], recall[-1] = 1.0, 0.0
    padded = np.concatenate([[recall[0]], recall, [0.0]])
    step = np.convolve(padded, [-0.5, 0, 0.5], "valid")
    return float(np.dot(precision, step))
