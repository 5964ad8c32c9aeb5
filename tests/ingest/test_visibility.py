import numpy as np

from ingest.config import VisibilityConfig
from ingest.rooms import match_rooms
from ingest.visibility import coverage, room_embedding


def test_weighted_kmeans_suppresses_a_view_into_another_room():
    e1, e2 = np.eye(4)[0], np.eye(4)[1]
    feats = np.array([e1, e1 * 0.99 + e2 * 0.01, e1, e2])
    feats /= np.linalg.norm(feats, axis=1, keepdims=True)
    weights = np.array([0.6, 0.5, 0.7, 0.01])        # the last view looks through the door
    cfg = VisibilityConfig(clusters=2)
    purified, reps = room_embedding(feats, weights, cfg)
    assert 3 in reps.tolist()                        # its cluster still has a representative...
    assert purified @ e1 > 0.99                      # ...that hardly counts
    plain, _ = room_embedding(feats, weights, VisibilityConfig(clusters=2, purify=False))
    assert abs(plain @ e1 - np.sqrt(0.5)) < 0.01     # plain K-means: the two representatives averaged
    assert abs(np.linalg.norm(purified) - 1) < 1e-6
    single, reps = room_embedding(feats[:1], weights[:1], cfg)
    assert np.allclose(single, feats[0]) and reps.tolist() == [0]


def test_views_belong_to_the_room_they_were_taken_in(house_result):
    result, src = house_result
    house = src.ground_truth()
    rooms = [r for layout in result.layouts for r in layout.rooms]
    rv = result.room_views
    assert (rv.room_of_view >= 0).mean() > 0.9
    right = 0
    for view, k in zip(result.cloud.views, rv.room_of_view):
        if k < 0:
            continue
        x, y = view.pose[:2, 3]
        truth = [r for r in house.rooms if r.cell[0] <= x <= r.cell[2] and r.cell[1] <= y <= r.cell[3]]
        right += any(match_rooms([rooms[k].polygon], [t.polygon])[0] > 0.5 for t in truth)
    assert right >= 0.9 * (rv.room_of_view >= 0).sum()
    w = rv.weight[rv.room_of_view >= 0]
    assert (w >= 0).all() and (w <= 1).all() and (w > 0).mean() > 0.9   # 0: a view out of its room
    # the stored weight is the view's coverage of its room
    layout = result.layouts[0]
    view = result.cloud.views[0]
    k = rv.room_of_view[0]
    assert coverage(view, layout, rooms[k].mask, result.floors[0], 8) == rv.weight[0]
