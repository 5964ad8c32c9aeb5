"""The free space a place graph asserts, rasterised: hand-checked small cases."""
import numpy as np
import pytest

from planner.errors import PlannerInputError
from planner.free_space import FREE, OCCUPIED, UNKNOWN, free_space_raster


def cell(space, x, y):
    c, r = ((np.array([x, y]) - space.origin) // space.resolution).astype(int)
    return space.occupancy[r, c], space.navigable[r, c]


def test_discs_corridors_and_boxes():
    # two places 2 m apart with 0.5 m radii: their discs do not meet, the edge's corridor does
    space = free_space_raster(np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([0.5, 0.5]),
                              np.array([[0, 1]]), np.array([[1.8, 0.3, 2.2, 0.7]]),
                              resolution=0.1, robot_radius=0.2)
    assert space.resolution == 0.1 and space.origin == pytest.approx((-0.6, -0.6))
    assert cell(space, 0.02, 0.02) == (FREE, True)          # a place: free, navigable
    assert cell(space, 1.02, 0.42)[0] == FREE               # the corridor, 0.45 m wide each way
    assert cell(space, 1.02, 0.42)[1] == False              # noqa: E712 - within 0.2 of unknown
    assert cell(space, 1.02, 0.62)[0] == UNKNOWN            # beyond the corridor
    assert cell(space, 2.02, 0.52) == (OCCUPIED, False)     # the object's footprint
    assert cell(space, 2.02, 0.12) == (FREE, False)         # 0.2 m from the object
    assert cell(space, 2.02, -0.2) == (FREE, True)
    # without the edge the gap between the discs is unknown
    apart = free_space_raster(np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([0.5, 0.5]),
                              np.zeros((0, 2)), np.zeros((0, 4)), resolution=0.1)
    assert cell(apart, 1.02, 0.02)[0] == UNKNOWN


def test_a_large_extent_gets_a_coarser_grid_and_radii_must_be_positive():
    space = free_space_raster(np.array([[0.0, 0.0], [500.0, 500.0]]), np.array([1.0, 1.0]),
                              np.zeros((0, 2)), np.zeros((0, 4)))
    assert space.occupancy.size <= 4_100_000 and space.resolution > 0.05
    with pytest.raises(PlannerInputError, match="radi"):
        free_space_raster(np.array([[0.0, 0.0]]), np.array([0.0]), np.zeros((0, 2)),
                          np.zeros((0, 4)))
