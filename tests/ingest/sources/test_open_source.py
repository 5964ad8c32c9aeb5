"""The reader registry: every format is there, and each real data folder is claimed by exactly
one reader, so auto-detection does not depend on import order."""
from __future__ import annotations

from ingest.sources import _READERS, formats, open_source

READERS = {"7scenes", "tum", "rgbd-frame", "scannet", "scannet-pointcloud", "open3d", "manifest",
           "pointcloud"}


def test_formats_registered():
    assert READERS <= set(formats())


def test_each_real_folder_has_one_reader(shared_data):
    cases = {"7scenes-redkitchen": "7scenes", "rgbd-single-frames": "rgbd-frame",
             "rgbd-single-frames/NYU_color.ppm": "rgbd-frame",
             "scannet-scene0000_00": "scannet-pointcloud",
             "scannet-scene0000_00/scene0000_00_vert_all.npy": "scannet-pointcloud",
             "mp3d-connectivity": "mp3d-connectivity"}
    formats()
    for rel, want in cases.items():
        claimed = [name for name, (detect, _) in _READERS.items() if detect(shared_data / rel)]
        assert claimed == [want], rel
        if want != "mp3d-connectivity":                    # that one needs scan=
            assert open_source(shared_data / rel).format == want
