"""Recognition study: the metric on hand-built verdicts, box matching on hand-built boxes, and
the variants on the ground-truth candidates of one generated house (no rendering)."""
from __future__ import annotations

import numpy as np
import pytest

from bench import recognition as rec
from bench.matching import box_iou, match_boxes
from bench.navigation import house_for
from ingest.config import NavigationConfig, RoomsConfig
from ingest.sources.synthetic.model import Obstacle


def test_recognition_accuracy_of_known_verdicts():
    truth = np.array([1, 0, 1, 0], bool)
    draws = np.array([[1, 1, 0, 0],      # 1 of 2 right
                      [0, 0, 0, 0],      # predicts nothing: left out of RA
                      [1, 0, 1, 0]], bool)  # 2 of 2 right
    s = rec.recognition_accuracy(draws, truth)
    assert s.ra == pytest.approx(75.0)                  # mean(1/2, 2/2)
    assert s.predicted == pytest.approx(4 / 3)
    assert s.correct == pytest.approx(1.0)
    assert s.recall == pytest.approx(50.0)              # 1 of 2 movable on average
    assert np.isnan(rec.recognition_accuracy(np.zeros((1, 4), bool), truth).ra)
    one = rec.recognition_accuracy(np.array([0, 1, 1, 1], bool), truth)
    assert (one.ra, one.recall) == (pytest.approx(100 / 3), pytest.approx(50.0))


def test_box_matching():
    assert box_iou((0, 0, 2, 2), (1, 0, 3, 2)) == pytest.approx(2 / 6)
    assert box_iou((0, 0, 1, 1), (2, 2, 3, 3)) == 0.0
    truth = [(0, 0, 2, 2), (5, 5, 6, 6)]
    built = [(0.1, 0, 2, 2.1), (1.9, 0, 3, 2), (5.2, 5.1, 6, 6), (9, 9, 10, 10)]
    assert match_boxes(built, truth) == [0, None, 1, None]   # second: IoU 0.1/2.9 too small


def test_random_variant_is_seeded_and_fair():
    case = rec.FloorCase(None, None, 0.05, (0, 0), [None] * 40, np.zeros(40, bool), [""] * 40)
    a, calls = rec.run_variant(case, None, False, np.random.default_rng(3))
    b, _ = rec.run_variant(case, None, False, np.random.default_rng(3))
    assert calls == 0 and a.shape == (rec.RANDOM_DRAWS, 40) and (a == b).all()
    assert 0.45 < a.mean() < 0.55


@pytest.fixture(scope="module")
def cases():
    _, house = house_for(0, 0)
    return house, rec.truth_cases(house)


def test_ground_truth_candidates_carry_the_movable_flags(cases):
    house, floor_cases = cases
    by_id = {o.instance_id: o for o in house.objects}
    cands = [c for fc in floor_cases for c in fc.candidates]
    truth = np.concatenate([fc.truth for fc in floor_cases])
    assert [by_id[c.object_id].movable for c in cands] == truth.tolist()
    # every obstacle stands in a doorway, on the skeleton: all are candidates
    assert {o.instance_id for o in house.obstacles} <= {c.object_id for c in cands}


def test_variants_on_one_house(cases):
    house, floor_cases = cases
    results = {name: [rec.run_variant(fc, eff, sem, np.random.default_rng(0)) for fc in floor_cases]
               for name, eff, sem in rec.VARIANTS}
    pred = {k: np.concatenate([v for v, _ in r], axis=1) for k, r in results.items()}
    calls = {k: sum(c for _, c in r) for k, r in results.items()}
    cands = [c for fc in floor_cases for c in fc.candidates]
    movable_label = np.array([rec.verifier().is_movable(c) for c in cands])
    # semantic filtering alone: verdict = the text verifier's on the oracle label (for every
    # candidate that joined the graph, each verified once)
    sf = pred["SF (text)"][0]
    assert not (sf & ~movable_label).any()
    assert calls["SF (text)"] >= sf.sum()
    # EF + SF verifies exactly what EF kept, and confirms the verifier's share of it
    for eff in ("K-shell", "detour"):
        kept, both = pred[f"EF ({eff})"][0], pred[f"EF ({eff}) + SF"][0]
        assert calls[f"EF ({eff}) + SF"] == kept.sum()
        assert (both == (kept & movable_label)).all()
    # passable = what EF kept with P(movable) >= min_movable_probability: the verdict's and more
    kept, passable = pred["EF (K-shell)"][0], pred["EF (K-shell) + SF passable"][0]
    p = np.array([rec.verifier().score(c) for c in cands])
    floor = rec.NavigationConfig().min_movable_probability
    assert (passable == (kept & (p >= floor))).all()
    assert (pred["EF (K-shell) + SF"][0] <= passable).all()
    # the verifier is a general model: what it confirms of the look-alikes is what it thinks of
    # their labels, nothing looked up
    look = np.array([isinstance(o, Obstacle) and o.role == "lookalike"
                     for o in ({x.instance_id: x for x in house.objects}[c.object_id] for c in cands)])
    assert ((sf & look) <= movable_label).all()


def test_pooled_rows_sum_over_houses():
    t1, t2 = np.array([1, 0], bool), np.array([0, 0, 1], bool)
    raw = []
    for name, _, _ in rec.VARIANTS:
        raw += [dict(house=1, category="a", candidates_from="built", variant=name, n=2, calls=2,
                     pred=np.array([[1, 1]], bool), truth=t1),
                dict(house=2, category="b", candidates_from="ground truth", variant=name, n=3,
                     calls=1, pred=np.array([[0, 0, 1]], bool), truth=t2)]
    pooled = rec.pooled(raw)
    assert len(pooled) == 2 * len(rec.VARIANTS)           # built and ground truth apart
    built, truth = pooled[0], pooled[len(rec.VARIANTS)]
    assert (built["candidates_from"], truth["candidates_from"]) == ("built", "ground truth")
    assert (built["candidates"], built["truly_movable"], built["calls"]) == (2, 1, 2)
    assert built["ra"] == pytest.approx(50.0)             # 1 right of 2 predicted
    assert (truth["candidates"], truth["ra"], truth["recall"]) == (3, 100.0, 100.0)


def test_verifier_accuracy_by_hand():
    a = rec.verifier_accuracy(["a", "b", "c", "d"], np.array([0.9, 0.8, 0.1, 0.2]),
                              np.array([1, 0, 1, 0], bool))
    assert (a["tp"], a["fp"], a["fn"], a["tn"]) == (1, 1, 1, 1)
    assert a["accuracy"] == a["precision"] == a["recall"] == 50.0
    low = rec.verifier_accuracy(["a", "b", "c", "d"], np.array([0.9, 0.8, 0.1, 0.2]),
                                np.array([1, 0, 1, 0], bool), threshold=0.1)
    assert (low["tp"], low["fp"], low["fn"], low["tn"]) == (2, 2, 0, 0)


@pytest.fixture(scope="module")
def built():
    _, house = house_for(3, 0)                       # a blocking house
    return house, rec.built_cases(house, dict(width=160, height=120, stride=8))


def test_built_candidates_truth_is_their_best_overlap(built):
    house, (floor_cases, found, timings, missed) = built
    assert floor_cases and set(timings) >= {"fusion", "objects", "navigation"}
    movable_ids = {o.instance_id for o in house.movable_obstacles}
    assert found <= movable_ids
    assert len(found) + len(missed) == len(movable_ids)
    for fc in floor_cases:
        for cand, truth in zip(fc.candidates, fc.truth):
            # the footprint is the built box padded by robot radius + one cell
            half = np.asarray(cand.half_extents) - (NavigationConfig().robot_radius +
                                                    RoomsConfig().resolution)
            box = (*(cand.position[:2] - half), *(cand.position[:2] + half))
            ious = [box_iou(box, (o.bbox_min[0], o.bbox_min[1], o.bbox_max[0], o.bbox_max[1]))
                    for o in house.objects]
            best = int(np.argmax(ious))
            assert truth == (ious[best] >= rec.MATCH_IOU and house.objects[best].movable)
