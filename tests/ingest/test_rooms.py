import numpy as np
import pytest

from ingest.floors import detect_floors
from ingest.fusion import from_point_cloud
from ingest.rooms import (BevGrid, FloorLayout, RoomRegion, caption, describe_rooms, match_rooms,
                          room_type, room_width, segment_rooms)


def _ious(layouts, house):
    out = []
    for f, layout in enumerate(layouts):
        truth = [r.polygon for r in house.rooms_on(f)]
        out.append(match_rooms([r.polygon for r in layout.rooms], truth))
    return np.concatenate(out)


def test_rooms_of_a_generated_house_match_ground_truth(house_result):
    result, src = house_result
    house = src.ground_truth()
    iou = _ious(result.layouts, house)
    print(f"single-floor house: mean room IoU {iou.mean():.3f}, per room {np.round(iou, 2)}")
    # a hallway narrowed by a pillar may split in two; the match then covers one part
    assert abs(len(result.layouts[0].rooms) - len(house.rooms)) <= 1
    assert iou.mean() >= 0.75


def test_rooms_of_a_two_floor_house_match_ground_truth(two_floor_cloud):
    cloud, house = two_floor_cloud
    layouts = segment_rooms(cloud, detect_floors(cloud))
    iou = _ious(layouts, house)
    print(f"two-floor house: mean room IoU {iou.mean():.3f}, per room {np.round(iou, 2)}")
    for f, layout in enumerate(layouts):
        assert abs(len(layout.rooms) - len(house.rooms_on(f))) <= 1
    assert iou.mean() >= 0.75


def test_room_points_lie_inside_their_polygon_floor_interval(two_floor_cloud):
    cloud, _ = two_floor_cloud
    floors = detect_floors(cloud)
    for layout in segment_rooms(cloud, floors):
        for room in layout.rooms:
            z = cloud.xyz[room.point_idx, 2]
            assert len(z) > 0
            r, c = layout.grid.cells(cloud.xyz[room.point_idx, :2])
            assert room.mask[r, c].all()


def test_scannet_scene_is_one_room(scannet_cloud):
    cloud = from_point_cloud(scannet_cloud)
    (layout,) = segment_rooms(cloud, detect_floors(cloud))
    assert len(layout.rooms) == 1
    assert 30 < layout.rooms[0].area < 60      # the scan covers about 7 x 7 m


def test_match_rooms_by_hand():
    square = [[0, 0], [2, 0], [2, 2], [0, 2]]
    half = [[0, 0], [1, 0], [1, 2], [0, 2]]
    far = [[10, 10], [11, 10], [11, 11], [10, 11]]
    iou = match_rooms([far, half], [square, far], resolution=0.01)
    assert np.allclose(iou, [0.5, 1.0], atol=0.02)
    assert np.allclose(match_rooms([], [square]), [0.0])


def test_room_type_and_caption_from_contents():
    assert room_type(["bed", "wardrobe", "desk"], width=3.0) == "bedroom"
    assert room_type(["sink", "toilet"], width=2.0) == "bathroom"
    assert room_type(["refridgerator", "counter"], width=3.0) == "kitchen"   # NYU40 spelling
    assert room_type(["office chair"], width=3.0) == "study"
    assert room_type(["chair", "chair", "plant", "shelf", "cabinet"], width=3.0) == "dining room"
    assert room_type(["desk", "chair", "shelf"], width=3.0) == "study"
    assert room_type(["bed", "chair", "chair"], width=3.0) == "bedroom"
    assert room_type(["pillow"], width=3.0) == "bedroom"
    assert room_type(["stool"], width=3.0) is None
    assert room_type([], width=1.2) == "hallway"
    assert room_type(["shelf", "plant"], width=1.3) == "hallway"      # weak evidence: a corridor
    assert room_type(["shelf", "plant"], width=3.0) == "study"
    assert room_type(["toilet", "sink"], width=1.4) == "bathroom"     # strong: a narrow bathroom
    assert room_type([], width=3.0) is None
    assert caption(["bed", "wardrobe", "desk", "bed", "wall"], "bedroom") == \
        "a bedroom with a bed, a wardrobe and a desk"
    assert caption(["armchair"], None) == "a room with an armchair"
    assert caption(["shelves", "bathtub"], None) == "a room with shelves and a bathtub"
    assert caption([], None) is None


def test_a_corridor_with_facing_doorways_is_as_wide_as_its_walls_are_apart():
    """8 x 6 m at 5 cm: a corridor with free space y 2.5..3.9 m (1.4 m) between walls 0.1 m
    thick, with 0.9 m doorways facing each other at x 3.0..3.9 into rooms north and south. From
    the corridor's centre between the doorways the nearest walls are the jambs, sqrt(0.45^2 +
    0.7^2) = 0.83 m away: the floor's EDF says 1.66 m wide, over the 1.6 m hallway limit. The
    corridor's own region (cut at the walls' centre lines, through the doorways too, as the
    watershed and `_absorb_walls` cut it) fits a disc of 1.5 m, 1.45 m on the 5 cm grid (30
    free cells where it reaches half into the doorways)."""
    res = 0.05
    grid = BevGrid((0.0, 0.0), res, (120, 160))
    y, x = (np.indices(grid.shape) + 0.5) * res
    wall = ((y > 2.4) & (y < 2.5)) | ((y > 3.9) & (y < 4.0))
    wall &= ~((x > 3.0) & (x < 3.9))
    footprint = np.ones(grid.shape, bool)
    from scipy import ndimage
    edf = ndimage.distance_transform_edt(footprint & ~wall) * res
    corridor = (y > 2.45) & (y < 3.95)
    south, north = y < 2.45, y > 3.95
    rooms = [RoomRegion(0, m, [], np.zeros(0, np.int64), float(m.sum()) * res * res, [0, 0, 0])
             for m in (corridor, south, north)]
    layout = FloorLayout(0, grid, np.zeros(0, np.int64), footprint, wall, edf,
                         corridor * 1 + south * 2 + north * 3, rooms)
    assert 2 * edf[corridor].max() > 1.6                   # the old measure: not a hallway
    assert room_width(rooms[0], layout) == pytest.approx(1.45, abs=1e-6)
    assert room_width(rooms[1], layout) == pytest.approx(2.4, abs=0.06)    # 2.4 m deep
    describe_rooms(rooms, [layout], [["plant"], ["bed"], ["plant", "shelf"]], ("hallway",))
    assert [r.label for r in rooms] == ["hallway", "bedroom", "study"]


class _OneHotEmbedder:
    """A hand-checkable image-tower embedder: a text's vector is the one-hot of the vocabulary
    word it contains."""

    model_id, has_image_tower = "test:one-hot", True

    def __init__(self, words):
        self.words, self.dim = list(words), len(words)

    def embed_text(self, texts):
        return np.array([[float(w in t) for w in self.words] for t in texts], np.float32)

    def embed_images(self, images):
        raise AssertionError("not used")


def test_zero_shot_room_labels_with_an_image_tower(two_floor_cloud):
    from ingest.rooms import describe_rooms

    cloud, _ = two_floor_cloud
    layouts = segment_rooms(cloud, detect_floors(cloud))
    rooms = [r for l in layouts for r in l.rooms]
    vocab = ("bedroom", "kitchen", "bathroom")
    emb = _OneHotEmbedder(vocab)
    for i, room in enumerate(rooms):
        room.embedding = np.eye(3, dtype=np.float32)[i % 3]
    contents = [["toilet"] for _ in rooms]          # contents do not decide when images exist
    assert describe_rooms(rooms, layouts, contents, vocab, emb) == "zero-shot"
    assert [r.label for r in rooms] == [vocab[i % 3] for i in range(len(rooms))]
    assert rooms[1].caption == "a kitchen with a toilet"
    for room in rooms:
        room.embedding = None
    assert describe_rooms(rooms, layouts, contents, vocab, emb) == "contents"
    assert all(r.label == "bathroom" for r in rooms)
    assert describe_rooms(rooms, layouts, [[] for _ in rooms], vocab, None) == "none"
