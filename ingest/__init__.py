"""HeroDB ingest worker: sources -> fusion -> floors -> rooms -> objects -> navigation -> commit.

    from ingest import ingest, build, load_config
    version = ingest(db, "path/to/capture", "kitchen", config=load_config(overrides=["fusion.voxel_size=0.05"]))

Names are loaded on first use, so `import ingest.sources` stays light.
"""
from __future__ import annotations

import importlib
import os

# OpenMP threads (Open3D, scikit-learn, torch) sleep when idle instead of spinning: spinning
# doubled the CPU of an in-process ingest on a 2-core machine (45 against 25 CPU s for 8 small
# houses, the same outputs). Read when the OpenMP runtime loads: a process that loaded it
# before importing ingest keeps its own setting, as does one that sets the variable.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_EXPORTS = {
    "ingest": "ingest.api", "build": "ingest.api",
    "IngestConfig": "ingest.config", "load_config": "ingest.config",
    "run_pipeline": "ingest.pipeline", "IngestResult": "ingest.pipeline", "STAGES": "ingest.pipeline",
    "FusedCloud": "ingest.fusion", "View": "ingest.fusion", "fuse": "ingest.fusion",
    "from_point_cloud": "ingest.fusion",
    "detect_floors": "ingest.floors", "FloorInterval": "ingest.floors",
    "segment_rooms": "ingest.rooms", "RoomRegion": "ingest.rooms", "FloorLayout": "ingest.rooms",
    "room_embedding": "ingest.visibility",
    "build_navigation": "ingest.navigation", "TextVerifier": "ingest.navigation",
    "ClipVerifier": "ingest.navigation", "VlmVerifier": "ingest.navigation",
    "render_result": "ingest.render",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'ingest' has no attribute {name!r}")
