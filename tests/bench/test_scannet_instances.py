"""Box AP of the ScanNet class-agnostic instance study on hand-made boxes."""
import numpy as np
import pytest

from bench.scannet_instances import box_ap, box_iou_3d, gt_boxes


def test_box_iou_3d_by_hand():
    a = np.array([[0, 0, 0, 2, 2, 2]], float)
    b = np.array([[1, 0, 0, 3, 2, 2], [5, 5, 5, 6, 6, 6], [0, 0, 0, 2, 2, 2]], float)
    assert box_iou_3d(a, b)[0] == pytest.approx([4 / 12, 0.0, 1.0])


def test_box_ap_perfect_half_and_none():
    gt = np.array([[0, 0, 0, 1, 1, 1], [3, 3, 3, 4, 4, 4]], float)
    assert box_ap(gt, gt.copy(), np.ones(2), 0.5) == pytest.approx(1.0)
    one = box_ap(gt, gt[:1].copy(), np.ones(1), 0.5)
    assert 0.0 < one < 1.0
    assert box_ap(gt, gt + 10, np.ones(2), 0.25) == 0.0


def test_gt_boxes_skip_walls_floors_and_small_instances():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 1, (400, 3))
    instance = np.repeat([1, 2, 3, 4], [150, 150, 50, 50])
    semantic = np.repeat([5, 1, 5, 5], [150, 150, 50, 50])       # instance 2 is a wall
    boxes = gt_boxes(xyz, instance, semantic)
    assert boxes.shape == (1, 6)
    assert boxes[0] == pytest.approx(np.concatenate([xyz[:150].min(0), xyz[:150].max(0)]))


def test_rotated_turns_positions_about_z_and_keeps_colours():
    from bench.scannet_instances import rotated

    vert = np.array([[1.0, 0.0, 0.5, 10, 20, 30], [0.0, 2.0, 1.0, 40, 50, 60]])
    out = rotated(vert, 90)
    assert out[:, :3] == pytest.approx(np.array([[0.0, 1.0, 0.5], [-2.0, 0.0, 1.0]]))
    assert (out[:, 3:] == vert[:, 3:]).all() and (vert[0, :3] == [1.0, 0.0, 0.5]).all()


def test_gt_boxes_with_ids_name_the_instances_kept():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 1, (400, 3))
    instance = np.repeat([1, 2, 3, 7], [150, 150, 50, 50])
    semantic = np.repeat([5, 5, 5, 1], [150, 150, 50, 50])       # 3 too small, 7 a wall
    boxes, ids = gt_boxes(xyz, instance, semantic, with_ids=True)
    assert ids.tolist() == [1, 2] and boxes.shape == (2, 6)


def test_per_prediction_ranks_and_names_the_instances_a_prediction_merges():
    """By hand: 10 points; GT instances 1 (points 0-3), 2 (4-6) and a wall (7-9, NYU40 1).
    Prediction object 0 takes points 0-5 (4 of GT 1, 2 of GT 2), object 2 takes 6-9 (1 of GT 2,
    3 wall); object 1 was too small to score."""
    from bench.scannet_instances import per_prediction

    instance = np.array([1, 1, 1, 1, 2, 2, 2, 3, 3, 3])
    semantic = np.array([5, 5, 5, 5, 5, 5, 5, 1, 1, 1])
    labels = np.array([0, 0, 0, 0, 0, 0, 2, 2, 2, 2])
    iou = np.array([[0.6, 0.0], [0.2, 0.1]])          # GT ids 1, 2 x predictions 0, 2
    rows = per_prediction(labels, instance, semantic, [0, 2], np.array([0.3, 0.8]), iou,
                          np.array([1, 2]))
    assert [r["rank"] for r in rows] == [1, 2] and [r["points"] for r in rows] == [4, 6]
    second, first = rows[1], rows[0]
    assert (second["best_gt"], second["best_box_iou"]) == (1, 0.6)
    assert (second["top_gt"], second["top_share"], second["second_gt"],
            second["second_share"]) == (1, 0.667, 2, 0.333)      # rounded to 3 places
    assert second["structure_share"] == 0.0 and second["top_cover"] == 1.0   # all of GT 1
    assert (first["top_gt"], first["top_share"], first["second_gt"]) == (2, 0.25, 0)
    assert first["structure_share"] == 0.75 and first["best_gt"] == 2
    assert first["top_cover"] == 0.333                # 1 of GT 2's 3 points
