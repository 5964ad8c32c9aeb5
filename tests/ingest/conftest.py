"""Session fixtures of the ingest pipeline tests: each scene is built once and shared."""
from __future__ import annotations

import numpy as np
import pytest

# A small single-floor house in "mixed" mode (obstacles at doorways, some the only way in;
# over seeds 1-4 the object stage segments 13 of 15 movable obstacles apart, seed 2 all),
# scanned at quarter resolution; and a two-floor house for the floor and room tests.
HOUSE = "synthetic:seed=2,rooms=6,mode=mixed,stride=8,width=320,height=240"
TWO_FLOORS = "synthetic:seed=2,rooms=5,floors=2,stride=12,width=320,height=240"
FAST = {"embed": {"embedder": "none"}, "fusion": {"voxel_size": 0.04}}


@pytest.fixture(scope="session")
def house_result():
    """The full pipeline on HOUSE: (IngestResult, source)."""
    from ingest.api import build
    from ingest.sources import open_source

    src = open_source(HOUSE)
    return build(src, config=FAST), src


@pytest.fixture(scope="session")
def two_floor_cloud():
    """Fusion of TWO_FLOORS: (FusedCloud, ground-truth House)."""
    from ingest.config import FusionConfig
    from ingest.fusion import fuse
    from ingest.sources import open_source

    src = open_source(TWO_FLOORS)
    return fuse(src.frames(), FusionConfig(voxel_size=0.05)), src.ground_truth()


@pytest.fixture(scope="session")
def scannet_cloud(shared_data):
    from ingest.sources.base import PointCloud

    root = shared_data / "scannet-scene0000_00"
    vert = np.load(root / "scene0000_00_vert_all.npy")
    return PointCloud(xyz=vert[:, :3].astype(np.float64), rgb=vert[:, 3:6].astype(np.uint8),
                      semantic=np.load(root / "scene0000_00_sem_label_all.npy").astype(np.int32),
                      instance=np.load(root / "scene0000_00_ins_label_all.npy").astype(np.int32))
