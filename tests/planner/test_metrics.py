from __future__ import annotations

import math

import numpy as np
import pytest

from planner.costs import DEFAULT_COSTS, UNKNOWN_COST, category, interaction_cost
from planner.metrics import Episode, compare, episode, navigation_error, path_length, spl, success


def test_basic_metrics_by_hand():
    assert path_length(np.array([[0, 0, 0], [3, 4, 0], [3, 4, 2]])) == 7.0
    assert path_length(np.zeros((1, 3))) == 0.0
    assert navigation_error([1, 1, 0], [4, 5, 0]) == 5.0
    assert success([0, 0, 0], [1.5, 0, 0]) and not success([0, 0, 0], [1.51, 0, 0])
    # SPL: (1 * 10/12 + 0 + 1 * 5/5) / 3 ; a path shorter than the optimum counts 1
    assert spl([True, False, True], [10, 4, 5], [12, 9, 4]) == pytest.approx((10 / 12 + 1) / 3)
    assert spl([], [], []) == 0.0
    with pytest.raises(ValueError):
        spl([True], [1, 2], [1])


def test_episode_from_a_trajectory():
    e = episode("t1", np.array([[0, 0, 0], [4, 0, 0], [4, 3, 0]]), [0, 0, 0], [4, 4, 0], 8.0)
    assert e.path_length == 7.0 and e.navigation_error == 1.0 and e.success
    stuck = episode("t2", np.zeros((0, 3)), [0, 0, 0], [3, 4, 0], 5.0)
    assert stuck.path_length == 0.0 and stuck.navigation_error == 5.0 and not stuck.success


def test_compare_pl_over_tasks_both_solved():
    base = [Episode("a", True, 20.0, 10.0, 0.5), Episode("b", False, 30.0, 12.0, 6.0),
            Episode("c", True, 12.0, 12.0, 1.0)]
    ours = [Episode("a", True, 11.0, 10.0, 0.2), Episode("b", True, 13.0, 12.0, 0.4),
            Episode("c", False, 40.0, 12.0, 3.0)]
    out = compare(base, ours)
    # only task a is solved by both: PL = its executed length for each method
    assert out["baseline"].pl == 20.0 and out["method"].pl == 11.0 and out["method"].pl_tasks == 1
    assert out["baseline"].sr == pytest.approx(2 / 3) and out["method"].sr == pytest.approx(2 / 3)
    assert out["baseline"].ne == pytest.approx(7.5 / 3) and out["method"].ne == pytest.approx(3.6 / 3)
    assert out["baseline"].spl == pytest.approx((10 / 20 + 0 + 1) / 3)
    assert out["method"].spl == pytest.approx((10 / 11 + 12 / 13) / 3)
    none = compare([Episode("x", False, 1, 1, 9)], [Episode("x", True, 1, 1, 0)])
    assert math.isnan(none["method"].pl) and none["method"].pl_tasks == 0
    with pytest.raises(ValueError):
        compare(base, ours[:2])


def test_interaction_costs():
    assert interaction_cost("carton") == DEFAULT_COSTS["carton"] == 1.5
    assert interaction_cost("Cardboard Box") == 1.5 and category("office_chair") == "chair"
    assert interaction_cost("shopping cart") == DEFAULT_COSTS["cart"]
    assert interaction_cost("grand piano") == UNKNOWN_COST
    assert interaction_cost("ball", 0.0) == 0.0 and interaction_cost("ball", float("nan")) == 0.5
    assert DEFAULT_COSTS["ball"] < DEFAULT_COSTS["carton"] < DEFAULT_COSTS["trolley"] < DEFAULT_COSTS["screen"]
    with pytest.raises(ValueError):
        interaction_cost("ball", -1.0)
