import numpy as np
import pytest

from herodb.errors import FailedPrecondition, InvalidArgument
from ingest.masks import GraphMaskProvider, SamMaskProvider


def test_graph_masks_split_colour_and_depth():
    color = np.full((60, 80, 3), 90, np.uint8)
    color[10:30, 10:30] = (220, 30, 30)           # a red square...
    depth = np.full((60, 80), 3.0, np.float32)
    depth[10:30, 10:30] = 1.5
    color[35:55, 20:70] = (30, 30, 220)           # ...and a blue strip, half near, half far
    depth[35:55, 20:45] = 1.0
    depth[35:55, 45:70] = 2.0
    m = GraphMaskProvider(min_area=50).masks(color, depth)
    assert m.shape == (60, 80) and m.dtype == np.int32
    red, near, far, bg = m[20, 20], m[45, 30], m[45, 60], m[5, 75]
    assert len({red, near, far, bg}) == 4 and 0 not in {red, near, far}
    assert (m[12:28, 12:28] == red).all()
    assert np.array_equal(m, GraphMaskProvider(min_area=50).masks(color, depth))   # deterministic


def test_graph_masks_reject_bad_input():
    with pytest.raises(InvalidArgument, match="depth"):
        GraphMaskProvider().masks(np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4), np.float32))
    with pytest.raises(InvalidArgument, match="colour"):
        GraphMaskProvider().masks(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.float32))


def test_sam_without_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(FailedPrecondition, match="checkpoint"):
        SamMaskProvider(tmp_path / "missing.pth", "vit_b")


def test_sam_without_the_package_is_a_clear_error(tmp_path):
    import importlib.util

    if importlib.util.find_spec("segment_anything") is not None:
        pytest.skip("segment-anything is installed here")
    ckpt = tmp_path / "sam_vit_b.pth"
    ckpt.write_bytes(b"not read: the import fails first")
    with pytest.raises(FailedPrecondition, match="segment-anything"):
        SamMaskProvider(ckpt, "vit_b")


def test_large_images_are_segmented_downscaled():
    color = np.full((480, 640, 3), 90, np.uint8)
    color[100:300, 100:300] = (220, 30, 30)
    depth = np.full((480, 640), 3.0, np.float32)
    m = GraphMaskProvider(max_side=320).masks(color, depth)
    assert m.shape == (480, 640)
    inside = m[110:290, 110:290]
    assert (inside == inside[0, 0]).all() and inside[0, 0] != m[400, 600] != 0
