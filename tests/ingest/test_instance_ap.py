import numpy as np
import pytest

from herodb.errors import InvalidArgument
from ingest.instance_ap import instance_ap, transfer_labels


def _gt():
    # three GT instances of 400 points, 100 wall points (semantic 1) that must not count
    ins = np.repeat([1, 2, 3, 0], [400, 400, 400, 100])
    sem = np.repeat([5, 5, 7, 1], [400, 400, 400, 100])
    return ins, sem


def test_perfect_prediction_scores_one():
    ins, sem = _gt()
    pred = np.where(ins > 0, ins + 10, 99)            # a wall "object" is excluded, not an FP
    r = instance_ap(ins, sem, pred)
    assert r.ap == pytest.approx(1.0) and r.ap50 == 1.0 and r.ap25 == 1.0
    assert r.n_gt == 3 and r.n_pred == 3


def test_partial_case_hand_computed():
    ins, sem = _gt()
    pred = np.zeros_like(ins)
    pred[:400] = 1                                 # exact: IoU 1
    pred[400:650] = 2                              # 250 of 400 points: IoU 0.625
    pred[800:1200] = 3
    pred[800:910] = 4                              # instance 3 split 290 / 110: IoU 0.725, 0.275
    r = instance_ap(ins, sem, pred)
    # constant scores give one operating point (p, r); ScanNet's integration: AP = p r/2 + r/2
    ap = lambda p, rec: 0.5 * p * rec + 0.5 * rec
    # IoU > 0.25: TP 3, FP 1 (the 110-point piece matches instance 3 a second time)
    assert r.ap25 == pytest.approx(ap(3 / 4, 1))
    # IoU > 0.5: TP 3, FP 1 (the piece is unmatched)
    assert r.ap50 == pytest.approx(ap(3 / 4, 1))
    # 0.50-0.60: as at 0.5; 0.65, 0.70: instance 2 missed (TP 2, FP 2, FN 1);
    # 0.75-0.95: only the exact one (TP 1, FP 3, FN 2)
    per = [ap(3 / 4, 1)] * 3 + [ap(2 / 4, 2 / 3)] * 2 + [ap(1 / 4, 1 / 3)] * 5
    assert r.ap == pytest.approx(np.mean(per))


def test_small_pieces_are_not_false_positives():
    ins, sem = _gt()
    pred = np.where(ins > 0, ins, 0)
    pred[:50] = 9                                  # under min_region_size (100): ignored
    assert instance_ap(ins, sem, pred).ap50 == pytest.approx(1.0)


def test_scores_rank_predictions():
    ins, sem = _gt()
    pred = np.zeros_like(ins)
    pred[:400] = 1
    pred[400:800] = 2
    pred[800:1000] = 3                             # a half of instance 3: IoU 0.5, a miss at 0.5
    good = instance_ap(ins, sem, pred, {1: 0.9, 2: 0.8, 3: 0.1})
    bad = instance_ap(ins, sem, pred, {1: 0.1, 2: 0.2, 3: 0.9})
    assert good.ap50 > bad.ap50


def test_transfer_by_knn_vote():
    src = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [5, 0, 0], [5.1, 0, 0]], float)
    labels = np.array([1, 1, 2, 3, 3])
    dst = np.array([[0.05, 0, 0], [5.05, 0, 0]])
    assert transfer_labels(src, labels, dst, k=3).tolist() == [1, 3]
    with pytest.raises(InvalidArgument):
        transfer_labels(src, labels[:3], dst)


def test_length_mismatch_is_an_error():
    ins, sem = _gt()
    with pytest.raises(InvalidArgument, match="transfer"):
        instance_ap(ins, sem, ins[:10])
