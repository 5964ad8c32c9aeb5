"""`ingest.polygon.approximate_polygon` is scikit-image's Douglas-Peucker without its module's
scipy.signal import: the same points, bit for bit, as skimage's own function."""
import numpy as np
import pytest
from skimage.measure import approximate_polygon as skimage_approximate_polygon

import ingest.rooms
from ingest.floors import detect_floors
from ingest.polygon import approximate_polygon
from ingest.rooms import segment_rooms


def test_a_hand_checked_chain():
    # an L with a 0.1 bump: the bump goes at tolerance 0.5, the corner stays
    chain = np.array([[0, 0], [0, 1], [0.1, 2], [0, 3], [3, 3], [0, 0]], float)
    assert approximate_polygon(chain, 0.5).tolist() == [[0, 0], [0, 3], [3, 3], [0, 0]]
    assert approximate_polygon(chain, 0.0) is chain
    assert approximate_polygon(chain, 0.01).tolist() == chain.tolist()


@pytest.mark.parametrize("tolerance", [0.3, 1.0, 2.5, 7.0])
def test_random_rings_match_skimage(tolerance):
    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(3, 200))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radius = rng.uniform(5, 30, n)
        ring = np.stack([radius * np.sin(angles), radius * np.cos(angles)], axis=1)
        ring = np.vstack([ring, ring[:1]])
        assert np.array_equal(approximate_polygon(ring, tolerance),
                              skimage_approximate_polygon(ring, tolerance))


def test_the_rooms_outlines_of_a_two_floor_house_match_skimage(two_floor_cloud, monkeypatch):
    cloud, _ = two_floor_cloud
    calls = []

    def recorded(ring, tolerance):
        calls.append((ring.copy(), tolerance))
        return approximate_polygon(ring, tolerance)

    monkeypatch.setattr(ingest.rooms, "approximate_polygon", recorded)
    segment_rooms(cloud, detect_floors(cloud))
    assert len(calls) >= 4
    for ring, tolerance in calls:
        assert np.array_equal(approximate_polygon(ring, tolerance),
                              skimage_approximate_polygon(ring, tolerance))
