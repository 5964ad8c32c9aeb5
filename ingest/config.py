"""One typed configuration for the ingest pipeline: a dataclass per stage, paper defaults.

Load from a TOML or JSON file whose top-level tables are the stage names, and override single
values with `stage.param=value` strings (the CLI's `--set`):

    cfg = load_config("ingest.toml", overrides=["floors.peak_ratio=0.5", "visibility.purify=false"])
"""
from __future__ import annotations

import dataclasses
import json
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from herodb.errors import InvalidArgument
from ingest.objects import ObjectConfig


@dataclass
class FusionConfig:
    method: str = "points"            # points: per-voxel means of back-projected pixels;
                                      # tsdf: Open3D VoxelBlockGrid TSDF (faster, smoother)
    voxel_size: float = 0.03          # metres per voxel of the fused cloud
    depth_min: float = 0.1            # metres; nearer depth is dropped
    depth_max: float = 6.0            # metres; farther depth is dropped (noise grows with range)
    pixel_stride: int = 2             # integrate every n-th depth pixel in u and v
    frame_stride: int = 1             # fuse every n-th frame
    max_views: int = 60               # frames kept as View (colour, depth, visibility) for semantics
    depth_tolerance: float = 0.05     # metres; a point is visible if it lies this close to the depth
    normal_radius: float = 0.1        # metres; radius of the normal estimation neighbourhood
    sdf_trunc: float = 0.08           # metres; TSDF truncation (thin surfaces survive, concave
                                      # corners round off by about this much less than it)
    min_weight: float = 1.0           # TSDF weight (frames integrated) a surface voxel needs


@dataclass
class FloorsConfig:
    bin_size: float = 0.01            # height histogram bin (paper: 0.01 m)
    peak_window: float = 0.2          # local maxima within +-0.2 m (paper)
    # keep maxima above this share of the strongest one. The paper keeps 90%; that loses a floor
    # whose area (or scan coverage) is half the largest one, so the default is lower.
    peak_ratio: float = 0.3
    smooth: float = 0.03              # metres; Gaussian smoothing of the histogram (noisy/sloped floors)
    horizontal_only: bool = True      # histogram only points with near-vertical normals, when known
    face_ratio: float = 0.3           # a slab's second face needs this share of its strongest peak
    slab_eps: float = 0.5             # DBSCAN eps (metres) grouping maxima of one slab
    min_floor_height: float = 1.8     # metres between a floor and its ceiling
    single_floor_ratio: float = 0.25  # one-floor scans: lowest maximum above this share is the floor


@dataclass
class RoomsConfig:
    resolution: float = 0.05          # metres per BEV cell
    wall_min_height: float = 0.6      # share of the floor-to-ceiling span a column must cover to be wall
    wall_band: tuple[float, float] = (0.2, 0.2)   # metres ignored above the floor / below the ceiling
    seed_low: float = 0.8             # hysteresis: seeds grow over EDF > seed_low * Otsu threshold,
    door_width: float = 1.1           # ... but never through a passage as narrow as a door (metres)
    open_ratio: float = 0.85          # regions meeting where EDF >= this share of the narrower one's peak merge
    camera_radius: float = 0.3        # metres; camera centres mark free floor around them
    min_room_area: float = 1.5        # m^2; smaller watershed regions join their neighbour
    polygon_tolerance: float = 0.1    # metres; Douglas-Peucker tolerance of the stored outline
    vocabulary: tuple[str, ...] = ("bedroom", "bathroom", "kitchen", "living room", "dining room",
                                   "study", "office", "hallway", "laundry room", "storage room")


@dataclass
class VisibilityConfig:
    purify: bool = True               # visibility-weighted K-means (False: plain K-means ablation)
    clusters: int = 5                 # K of the K-means over a room's view embeddings
    pixel_stride: int = 8             # back-project every n-th pixel when measuring coverage
    seed: int = 0


@dataclass
class NavigationConfig:
    resolution: float = 0.05          # metres per BEV cell of the floor map
    camera_radius: float = 0.4        # metres; dilation of camera-centre projections
    floor_band: float = 0.1           # metres around z_floor counted as floor support
    obstacle_min: float = 0.1         # metres above the floor where obstacles start
    obstacle_max: float = 1.5         # metres above the floor where obstacles end (robot height)
    robot_radius: float = 0.2         # metres; obstacles are dilated by this much
    waypoint_spacing: float = 0.5     # metres between nav-graph samples along ridges
    min_branch: float = 0.5           # metres; shorter skeleton spurs are pruned
    min_fragment: float = 1.0         # metres; skeleton fragments with less ridge are dropped
    candidate_max_height: float = 1.8  # metres; taller objects are never candidates
    candidate_distance: float = 0.3   # metres; objects this close to the free-space skeleton are candidates
    verifier: str = "auto"            # auto (clip with image weights, else text) | text | clip | vlm | none
    vlm_url: str = ""                 # OpenAI-compatible base URL, e.g. http://localhost:8000/v1
    vlm_model: str = ""
    vlm_api_key_env: str = "HERODB_VLM_API_KEY"   # environment variable holding the key
    vlm_timeout: float = 60.0
    clip_threshold: float = 0.5       # P(movable) above which CLIP says movable
    # the plan weighs the verifier's doubt (planner.costs.expected_cost: cost / P(movable)):
    # a kept candidate with P(movable) >= this becomes an interactive node (object movable,
    # movability_score = P); 1.0 would keep only certain ones
    min_movable_probability: float = 0.1
    # efficiency filtering before the verifier: "kshell" (the paper's method: KS-IF rank share
    # >= threshold), "detour" (mean detour saving >= threshold metres) or "none" (every
    # candidate that joins the graph is verified); threshold NaN = the planner's default
    efficiency: str = "kshell"
    efficiency_threshold: float = float("nan")
    join_radius: float = 2.0          # metres; interactive nodes join waypoints this far (+ extent):
                                      # far enough to reach the far side of a doorway whose skeleton
                                      # spur was pruned (line of sight still checked)


@dataclass
class GeometryConfig:
    voxel_size: float = 0.05          # metres; the stored point sets keep one point per voxel


@dataclass
class EmbedConfig:
    embedder: str = "auto"            # load_embedder name; "auto" picks the best available, "none" skips
    batch_size: int = 16


@dataclass
class IngestConfig:
    fusion: FusionConfig = field(default_factory=FusionConfig)
    floors: FloorsConfig = field(default_factory=FloorsConfig)
    rooms: RoomsConfig = field(default_factory=RoomsConfig)
    visibility: VisibilityConfig = field(default_factory=VisibilityConfig)
    objects: ObjectConfig = field(default_factory=ObjectConfig)   # the object stage's own
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    embed: EmbedConfig = field(default_factory=EmbedConfig)
    geometry: GeometryConfig = field(default_factory=GeometryConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return dataclasses.asdict(self)


def load_config(path: str | Path | None = None, overrides: typing.Iterable[str] = (),
                base: IngestConfig | None = None) -> IngestConfig:
    """Defaults, then the file at `path` (TOML or JSON), then `stage.param=value` overrides."""
    cfg = from_dict((base or IngestConfig()).to_dict())   # a deep copy
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text()
            data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
        except FileNotFoundError:
            raise InvalidArgument("config file not found", path=str(p)) from None
        except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
            raise InvalidArgument(f"cannot parse config: {exc}", path=str(p)) from None
        for stage, values in data.items():
            if not isinstance(values, dict):
                raise InvalidArgument("expected a table of parameters", path=str(p), field=stage)
            for name, value in values.items():
                _set(cfg, stage, name, value, origin=str(p))
    for item in overrides:
        key, sep, raw = item.partition("=")
        stage, dot, name = key.strip().partition(".")
        if not sep or not dot:
            raise InvalidArgument(f"override {item!r} is not stage.param=value", field="set")
        _set(cfg, stage, name, _parse_value(raw.strip()), origin=None)
    return cfg


def from_dict(data: dict[str, dict[str, Any]]) -> IngestConfig:
    cfg = IngestConfig()
    for stage, values in data.items():
        for name, value in values.items():
            _set(cfg, stage, name, value, origin=None)
    return cfg


def _parse_value(raw: str) -> Any:
    """TOML-ish scalars on the command line: numbers, true/false, [lists], else a string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _set(cfg: IngestConfig, stage: str, name: str, value: Any, origin: str | None) -> None:
    stages = {f.name for f in dataclasses.fields(cfg)}
    if stage not in stages:
        raise InvalidArgument(f"unknown stage {stage!r}; known: {', '.join(sorted(stages))}",
                              path=origin, field=stage)
    section = getattr(cfg, stage)
    hints = typing.get_type_hints(type(section))
    if name not in hints:
        raise InvalidArgument(f"unknown parameter; {stage} has: {', '.join(hints)}",
                              path=origin, field=f"{stage}.{name}")
    setattr(section, name, _coerce(value, hints[name], f"{stage}.{name}", origin))


def _coerce(value: Any, hint: Any, key: str, origin: str | None) -> Any:
    bad = InvalidArgument(f"expected {getattr(hint, '__name__', hint)}, got {value!r}",
                          path=origin, field=key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise bad
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise bad
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise bad
    if hint is str:
        if isinstance(value, str):
            return value
        raise bad
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise bad
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key, origin) for v in value)
        if len(value) != len(args):
            raise bad
        return tuple(_coerce(v, a, key, origin) for v, a in zip(value, args))
    raise bad
