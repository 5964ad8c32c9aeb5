"""Navigation: navigable area per floor, Voronoi nav graph, candidate obstacles, movability
verifiers and the traversability update (paper appendices 3-5; graph algorithms in `planner`).

Navigable area = (dilated camera centres OR floor support) minus obstacle points between
`obstacle_min` and `obstacle_max` above the floor (dilated by the robot radius). Candidate
obstacles are the objects lying on or near the skeleton of the free space the floor would have
without them (cells under an object count as free there): an obstacle in a doorway sits on that
skeleton, a wardrobe against a wall does not. Walls and other structure are never objects, and
the verifiers refuse structural labels besides.
"""
from __future__ import annotations

import base64
import io
import json
import os
import urllib.error
import urllib.request
from dataclasses import dataclass, field

import numpy as np
from PIL import Image
from scipy import ndimage
from skimage.morphology import disk

from herodb.errors import FailedPrecondition, InvalidArgument
from ingest.config import NavigationConfig
from ingest.floors import FloorInterval, assign_floors
from ingest.fusion import FusedCloud
from ingest.rooms import FloorLayout
from planner.navgraph import NavGraph
from planner.traversability import Candidate, TraversabilityResult, traversability_update
from planner.voronoi import skeleton, voronoi_graph


CEILING_BAND = 0.2      # metres below the ceiling whose points are ceiling, not wall


@dataclass
class FloorArea:
    """BEV rasters of one floor (on the room stage's grid)."""

    navigable: np.ndarray      # H x W bool
    occupancy: np.ndarray      # H x W uint8: 0 free, 1 occupied, 255 unknown
    open_area: np.ndarray      # H x W bool: navigable if no object were there
    obstacle_cells: dict[int, np.ndarray] = field(default_factory=dict)  # object index -> bool mask
    static: np.ndarray | None = None   # H x W bool: walls dilated by the robot radius


def navigable_area(cloud: FusedCloud, floor: FloorInterval, layout: FloorLayout,
                   point_object: np.ndarray, cfg: NavigationConfig) -> FloorArea:
    """`point_object[i]` is the object index of cloud point i (-1: structure or unsegmented)."""
    grid, res = layout.grid, layout.grid.resolution
    idx = layout.point_idx
    xyz = cloud.xyz[idx]
    h = xyz[:, 2] - floor.z_floor
    cams = cloud.camera_positions
    if len(cams):
        cams = cams[(cams[:, 2] > floor.z_floor) & (cams[:, 2] < floor.z_ceiling)]
    seen = ndimage.binary_dilation(grid.rasterize(cams[:, :2]), disk(round(cfg.camera_radius / res))) \
        if len(cams) else np.zeros(grid.shape, bool)
    support = ndimage.binary_closing(grid.rasterize(xyz[np.abs(h) < cfg.floor_band, :2]), disk(2))
    band = (h > cfg.obstacle_min) & (h < cfg.obstacle_max)
    owner = point_object[idx]
    robot = disk(max(1, round(cfg.robot_radius / res)))
    walls = grid.rasterize(xyz[band & (owner < 0), :2])
    static = ndimage.binary_dilation(walls, robot)
    cells: dict[int, np.ndarray] = {}
    for k in np.unique(owner[band & (owner >= 0)]):
        cells[int(k)] = grid.rasterize(xyz[band & (owner == k), :2])
    objects = np.zeros(grid.shape, bool)
    for mask in cells.values():
        objects |= mask
    # floor the scan missed but that free floor, walls or objects enclose all round is floor
    # too; a wall encloses also where it was seen only above the robot's height (furniture in
    # front of it hid its foot); walls and objects grow by a cell, so that gaps of a cell or
    # two between sparse points close (a door is far wider). No floor, unless floor was seen
    # there: the cells next to a wall, and those in an object's box (the inside of a wardrobe
    # seen only from the front)
    upper = grid.rasterize(xyz[(h >= cfg.obstacle_max) & (h < floor.z_ceiling - floor.z_floor
                                                            - CEILING_BAND) & (owner < 0), :2])
    floor_seen = seen | support
    structure = ndimage.binary_dilation(walls | upper, disk(1))
    inside = ndimage.binary_fill_holes(floor_seen | structure | ndimage.binary_dilation(objects, disk(1)))
    boxes = np.zeros(grid.shape, bool)
    for mask in cells.values():
        rows, cols = np.nonzero(mask)
        boxes[rows.min():rows.max() + 1, cols.min():cols.max() + 1] = True
    known = inside & ~walls & ~((structure | boxes) & ~floor_seen)
    navigable = known & ~static & ~ndimage.binary_dilation(objects, robot) if cells else known & ~static
    # under an object the floor is unseen: free there if it were moved (holes closed by the object)
    open_area = (known | ndimage.binary_dilation(objects, robot)) & ~static
    occupancy = np.full(grid.shape, 255, np.uint8)
    occupancy[known] = 0
    occupancy[static | objects] = 1
    return FloorArea(navigable, occupancy, open_area, cells, static)


def candidate_objects(area: FloorArea, resolution: float, distance: float) -> list[int]:
    """Objects whose cells lie within `distance` of the skeleton of the object-free space."""
    if not area.obstacle_cells:
        return []
    near = ndimage.binary_dilation(skeleton(area.open_area), disk(max(1, round(distance / resolution))))
    return sorted(k for k, cells in area.obstacle_cells.items() if (cells & near).any())


# --- movability verifiers ---------------------------------------------------------------------

@dataclass
class ObstacleCandidate(Candidate):
    """A planner candidate with what a verifier may look at besides its crop: the scene view the
    crop was cut from, and the object's index in the object stage's list."""

    scene: np.ndarray | None = None    # H x W x 3 uint8
    object_index: int = -1


STRUCTURAL = {"wall", "floor", "ceiling", "stairs", "railing", "column", "window", "door frame",
              "beam"}


class TextVerifier:
    """Offline default: the text embedder judges the object's caption (or label) against general
    descriptions of movable things and of fixed ones; P(movable) is a softmax over the two
    sides' best cosine similarities. The descriptions name no category of any source, so the
    verdict is the embedder's own and may be wrong (a "storage box" reads as a box): a failed
    push reported to the database is what corrects it."""

    name = "text"
    MOVABLE = ("a small light object that a person can easily push, roll or carry away",
               "a loose portable item standing on the floor that can be moved out of the way",
               "a lightweight package, toy or bag")
    FIXED = ("a heavy piece of furniture that stays where it is",
             "a large built-in fixture or appliance that is anchored in place",
             "part of the building structure, such as a wall or a column")
    TEMPERATURE = 0.02

    def __init__(self, embedder=None, threshold: float = 0.5) -> None:
        # the model (MiniLM when none is given: seconds of imports) and the prompts' vectors
        # come at the first text there is to judge (`prepare`), not here: scenes without a
        # labelled candidate never load it
        self._embedder, self._prompts = embedder, None
        self.threshold, self.calls = threshold, 0
        self._scores: dict[str, float] = {}     # text -> P(movable): repeated labels embed once

    def prepare(self) -> None:
        """Load the embedder (if none was given) and embed the prompts, now."""
        if self._prompts is None:
            if self._embedder is None:
                from herodb.embed import load_embedder
                from herodb.embed.registry import DEFAULT_TEXT_EMBEDDER
                self._embedder = load_embedder(DEFAULT_TEXT_EMBEDDER)
            self._prompts = self._embedder.embed_text(list(self.MOVABLE + self.FIXED))

    @property
    def embedder(self):
        self.prepare()
        return self._embedder

    @property
    def prompts(self) -> np.ndarray:
        self.prepare()
        return self._prompts

    @staticmethod
    def text_of(obstacle: Candidate) -> str:
        caption = getattr(obstacle, "caption", None)
        label = (obstacle.label or "").strip()
        return caption or (f"a {label}" if label else "")

    def score(self, obstacle: Candidate) -> float:
        self.calls += 1
        label = (obstacle.label or "").lower().strip()
        text = self.text_of(obstacle)
        if not text or label in STRUCTURAL:
            return 0.0
        if text not in self._scores:
            sims = self.embedder.embed_text([text])[0] @ self.prompts.T
            k = len(self.MOVABLE)
            best = np.array([sims[:k].max(), sims[k:].max()]) / self.TEMPERATURE
            p = np.exp(best - best.max())
            self._scores[text] = float(p[0] / p.sum())
        return self._scores[text]

    def is_movable(self, obstacle: Candidate) -> bool:
        return self.score(obstacle) >= self.threshold


class ClipVerifier:
    """Zero-shot CLIP: the crop against 'a movable ...' vs 'a fixed ...' prompts."""

    name = "clip"

    def __init__(self, embedder, threshold: float = 0.5) -> None:
        if not getattr(embedder, "has_image_tower", False):
            raise FailedPrecondition("the clip verifier needs an embedder with an image tower "
                                     f"({getattr(embedder, 'model_id', embedder)!r} has none)")
        self.embedder, self.threshold, self.calls = embedder, threshold, 0
        self.prompts = embedder.embed_text(
            ["a photo of a small movable object that a robot can push aside",
             "a photo of a heavy fixed piece of furniture or a wall"])

    def score(self, obstacle: Candidate) -> float:
        if obstacle.crop is None:
            return 0.0
        self.calls += 1
        sims = self.embedder.embed_images([obstacle.crop])[0] @ self.prompts.T * 100.0
        p = np.exp(sims - sims.max())
        return float(p[0] / p.sum())

    def is_movable(self, obstacle: Candidate) -> bool:
        return self.score(obstacle) >= self.threshold


VLM_PROMPT = (
    "You are the movability checker of a robot that navigates among movable obstacles. The first "
    "image is a crop of one object, the second the scene view it was seen in{label}. Answer 1 if "
    "a robot could push, roll or move this object aside to pass (a carton, a ball, a trolley, a "
    "folding screen, a light chair), or 0 if it is rigid, anchored, built in, too heavy or part "
    "of the building. Reply with the single digit 1 or 0.")


class VlmVerifier:
    """OpenAI-compatible chat endpoint (the paper used Gemini 2.5 Pro): temperature 0, the crop
    and the scene view as base64 PNG images, the answer read as 1 (movable) or 0."""

    name = "vlm"

    def __init__(self, url: str, model: str, api_key: str | None = None, timeout: float = 60.0):
        if not url or not model:
            raise InvalidArgument("the vlm verifier needs navigation.vlm_url and navigation.vlm_model",
                                  field="navigation.vlm_url")
        self.url = url.rstrip("/") + "/chat/completions"
        self.model, self.api_key, self.timeout, self.calls = model, api_key, timeout, 0

    def is_movable(self, obstacle: Candidate) -> bool:
        if obstacle.crop is None:
            return False      # nothing to show: conservatively static, no call
        scene = getattr(obstacle, "scene", None)
        images = [obstacle.crop] + ([scene] if scene is not None else [])
        content = [{"type": "text", "text": VLM_PROMPT.format(
            label=f" (a detector called it '{obstacle.label}')" if obstacle.label else "")}]
        content += [{"type": "image_url", "image_url": {"url": _data_url(im)}} for im in images]
        body = {"model": self.model, "temperature": 0, "max_tokens": 4,
                "messages": [{"role": "user", "content": content}]}
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        request = urllib.request.Request(self.url, json.dumps(body).encode(), headers)
        self.calls += 1
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:
                reply = json.load(response)
            text = reply["choices"][0]["message"]["content"]
        except (urllib.error.URLError, TimeoutError, KeyError, IndexError, ValueError) as exc:
            raise FailedPrecondition(f"vlm verifier at {self.url}: {exc}") from None
        return text.strip().startswith("1")


def _data_url(image: np.ndarray) -> str:
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _embeds_text(embedder) -> bool:
    return not str(getattr(embedder, "model_id", "")).startswith("precomputed:")


def make_verifier(cfg: NavigationConfig, embedder=None):
    """The verifier `navigation.verifier` names (None for 'none': no semantic filtering); 'auto'
    is CLIP with an image-tower embedder, else the text verifier (the pipeline's text embedder,
    or MiniLM when it has none that embeds text)."""
    if cfg.verifier == "auto" and getattr(embedder, "has_image_tower", False):
        return ClipVerifier(embedder, cfg.clip_threshold)
    if cfg.verifier in ("auto", "text"):
        return TextVerifier(embedder if embedder is not None and _embeds_text(embedder) else None)
    if cfg.verifier == "clip":
        return ClipVerifier(embedder, cfg.clip_threshold)
    if cfg.verifier == "vlm":
        return VlmVerifier(cfg.vlm_url, cfg.vlm_model, os.environ.get(cfg.vlm_api_key_env),
                           cfg.vlm_timeout)
    if cfg.verifier == "none":
        return None
    raise InvalidArgument(f"unknown verifier {cfg.verifier!r}; one of auto, text, clip, vlm, none",
                          field="navigation.verifier")


# --- the stage --------------------------------------------------------------------------------

@dataclass
class FloorNavigation:
    floor: int
    area: FloorArea
    graph: NavGraph                      # free waypoints + confirmed interactive nodes
    candidates: list[int]                # object indices considered
    update: TraversabilityResult | None  # planner result (scores, kept, confirmed per candidate)
    verifier: str = "none"               # name of the verifier that confirmed the candidates


def build_navigation(cloud: FusedCloud, floors: list[FloorInterval], layouts: list[FloorLayout],
                     objects, cfg: NavigationConfig, verifier=None) -> list[FloorNavigation]:
    """Per floor: navigable area, Voronoi graph, candidates, traversability update. Node ids are
    local (unique across floors); the pipeline renumbers them into the scene's id space."""
    point_object = objects.labels
    out, next_id = [], 0
    for f, (floor, layout) in enumerate(zip(floors, layouts)):
        area = navigable_area(cloud, floor, layout, point_object, cfg)
        grid = layout.grid
        # the navigable mask is already eroded by the robot radius: any ridge cell inside it
        # fits the robot, so clearance is not asked twice (that broke graphs at doorways)
        graph = voronoi_graph(area.navigable, grid.resolution, grid.origin, z=floor.z_floor, floor=f,
                              spacing=cfg.waypoint_spacing, min_spur=cfg.min_branch,
                              min_clearance=grid.resolution, min_fragment=cfg.min_fragment,
                              id_start=next_id)
        next_id += len(graph)
        chosen = [k for k in candidate_objects(area, grid.resolution, cfg.candidate_distance)
                  if _liftable(objects.objects[k], floor, cfg)]
        # footprints grow by the robot radius (and a cell) as the obstacle map did, so that the
        # segments joining an interactive node cross only free cells or its own footprint
        pad = cfg.robot_radius + grid.resolution
        cands = [_candidate(cloud, objects.objects[k], k, floor, f, pad) for k in chosen]
        update = None
        if cands and len(graph):
            update = traversability_update(
                graph, cands, area.navigable, grid.resolution, grid.origin, verifier=verifier,
                efficiency=None if cfg.efficiency == "none" else cfg.efficiency,
                threshold=None if np.isnan(cfg.efficiency_threshold) else cfg.efficiency_threshold, join_radius=cfg.join_radius, id_start=next_id,
                min_probability=cfg.min_movable_probability)
            graph = update.graph
            next_id += len(cands)
        out.append(FloorNavigation(f, area, graph, chosen, update,
                                   getattr(verifier, "name", "none")))
    return out


def _liftable(obj, floor: FloorInterval, cfg: NavigationConfig) -> bool:
    """Geometry alone rules out what no robot moves: taller than `candidate_max_height`, or
    reaching the ceiling (wall pieces, pillars, built-ins)."""
    lo, hi = float(obj.bbox_min[2]), float(obj.bbox_max[2])
    return hi - lo <= cfg.candidate_max_height and hi < floor.z_ceiling - 0.2


def _candidate(cloud: FusedCloud, obj, index: int, floor: FloorInterval, f: int, pad: float
               ) -> ObstacleCandidate:
    lo, hi = np.asarray(obj.bbox_min, float), np.asarray(obj.bbox_max, float)
    crop = scene = None
    views = {v.index: v for v in cloud.views}
    for ov in obj.views:                 # best view first
        view = views.get(ov.view_index)
        if view is not None and ov.crops:
            u0, v0, u1, v1 = ov.crops[min(1, len(ov.crops) - 1)]
            crop, scene = view.color[v0:v1, u0:u1], view.color
            if crop.size:
                break
    return ObstacleCandidate(object_id=index, position=np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2,
                                                                 floor.z_floor]),
                             half_extents=(hi[:2] - lo[:2]) / 2 + pad, label=obj.label or "",
                             crop=crop if crop is not None and crop.size else None, floor=f,
                             scene=scene, object_index=index)


def stairs_links(cloud: FusedCloud, floors: list[FloorInterval], navs: list[FloorNavigation]
                 ) -> list[tuple[int, int]]:
    """Local node-id pairs joining consecutive floors where the scan trajectory changed floor:
    the free waypoint nearest the last camera centre on one floor and the first on the next."""
    cams = cloud.camera_positions
    if len(floors) < 2 or len(cams) < 2:
        return []
    which = assign_floors(cams[:, 2] - 1.0, floors)   # cameras ride ~1.5 m above their floor
    links = set()
    for i in np.flatnonzero(which[1:] != which[:-1]):
        a, b = _nearest_free(navs[which[i]].graph, cams[i]), _nearest_free(navs[which[i + 1]].graph, cams[i + 1])
        if a is not None and b is not None:
            links.add((min(a, b), max(a, b)))
    return sorted(links)


def _nearest_free(graph: NavGraph, xyz: np.ndarray) -> int | None:
    free = np.flatnonzero(graph.kind == "free")
    if not len(free):
        return None
    return int(graph.ids[free[np.argmin(np.linalg.norm(graph.xyz[free, :2] - xyz[:2], axis=1))]])
