"""Rooms: BEV occupancy, wall map, distance field, Otsu seeds, watershed, lift to 3D (paper
appendix 1), and room labels/captions.

Per floor, the points between floor and ceiling are projected onto a BEV grid. A column is wall
when its points cover at least `wall_min_height` of the floor-to-ceiling span (walls and
tall furniture do, clutter does not). The Euclidean distance field (EDF) to the walls inside the
floor's footprint peaks at room centres; Otsu's threshold on it gives seeds, and the watershed of
-EDF from those seeds gives the room regions. Wall cells join their nearest region so that
outlines follow wall centres; each region lifts back to the points above it.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from skimage.filters import apply_hysteresis_threshold, threshold_otsu
from skimage.measure import find_contours
from skimage.morphology import disk
from skimage.segmentation import watershed

from ingest.config import RoomsConfig
from ingest.floors import FloorInterval, assign_floors
from ingest.fusion import FusedCloud
from ingest.polygon import approximate_polygon


@dataclass
class BevGrid:
    """A BEV raster: cell (row, col) covers x in origin[0] + col * res .. + res, y likewise by
    row (the `FloorMap` convention: origin is the corner of cell (0, 0))."""

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    @classmethod
    def around(cls, xy: np.ndarray, resolution: float, margin: float = 0.5) -> "BevGrid":
        lo = xy.min(axis=0) - margin
        hi = xy.max(axis=0) + margin
        shape = tuple(int(v) for v in np.ceil((hi - lo) / resolution)[::-1])
        return cls((float(lo[0]), float(lo[1])), resolution, shape)

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of points, clipped to the grid."""
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.clip(row, 0, self.shape[0] - 1), np.clip(col, 0, self.shape[1] - 1)

    def to_world(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """World (x, y) of fractional cell coordinates (cell centres at integer + 0.5)."""
        return np.stack([self.origin[0] + np.atleast_1d(cols) * self.resolution,
                         self.origin[1] + np.atleast_1d(rows) * self.resolution], axis=1)

    def rasterize(self, xy: np.ndarray) -> np.ndarray:
        mask = np.zeros(self.shape, dtype=bool)
        if len(xy):
            mask[self.cells(xy)] = True
        return mask


@dataclass
class RoomRegion:
    floor: int                       # index into the floor list
    mask: np.ndarray                 # H x W bool on the floor's grid (walls included)
    polygon: list[list[float]]       # [[x, y], ...] outline, not closed
    point_idx: np.ndarray            # indices of the cloud points lifted into this room
    area: float                      # m^2 of the mask
    centroid: list[float]            # [x, y, z_floor]
    label: str | None = None
    caption: str | None = None
    embedding: np.ndarray | None = None


@dataclass
class FloorLayout:
    """The BEV rasters of one floor that the room and navigation stages share."""

    floor: int
    grid: BevGrid
    point_idx: np.ndarray            # cloud points of this floor
    footprint: np.ndarray            # H x W bool: cells under any point of the floor
    wall: np.ndarray                 # H x W bool
    edf: np.ndarray                  # metres to the nearest wall (0 outside the footprint)
    labels: np.ndarray               # H x W int: 0 none, k = rooms[k - 1] of this floor
    rooms: list[RoomRegion] = field(default_factory=list)


def segment_rooms(cloud: FusedCloud, floors: list[FloorInterval],
                  config: RoomsConfig | None = None) -> list[FloorLayout]:
    """Rooms of every floor, one `FloorLayout` per floor."""
    cfg = config or RoomsConfig()
    which = assign_floors(cloud.xyz[:, 2], floors)
    return [_segment_floor(cloud, fl, np.flatnonzero(which == fl.level), cfg) for fl in floors]


def _segment_floor(cloud: FusedCloud, fl: FloorInterval, idx: np.ndarray,
                   cfg: RoomsConfig) -> FloorLayout:
    res = cfg.resolution
    xyz = cloud.xyz[idx]
    cams = cloud.camera_positions
    cams = cams[(cams[:, 2] > fl.z_floor) & (cams[:, 2] < fl.z_ceiling + 0.5), :2] if len(cams) else cams[:, :2]
    grid = BevGrid.around(np.vstack([xyz[:, :2], cams]), res)
    seen = grid.rasterize(xyz[:, :2])
    if len(cams):      # where the camera went is inside the floor too
        seen |= ndimage.binary_dilation(grid.rasterize(cams), disk(max(1, round(cfg.camera_radius / res))))
    footprint = ndimage.binary_fill_holes(
        ndimage.binary_closing(seen, structure=disk(max(1, round(0.15 / res)))))
    wall = _wall_map(xyz, grid, fl, cfg) & footprint
    free = footprint & ~wall
    edf = ndimage.distance_transform_edt(free) * res
    labels = _watershed_rooms(edf, free, cfg)
    labels = _absorb_walls(labels, footprint)
    rooms = []
    point_rows, point_cols = grid.cells(xyz[:, :2])
    point_room = labels[point_rows, point_cols]
    for k in range(1, int(labels.max()) + 1):
        mask = labels == k
        polygon = _outline(mask, grid, cfg.polygon_tolerance)
        rows, cols = np.nonzero(mask)
        cx, cy = grid.to_world(rows.mean() + 0.5, cols.mean() + 0.5)[0]
        rooms.append(RoomRegion(floor=fl.level, mask=mask, polygon=polygon,
                                point_idx=idx[point_room == k], area=float(mask.sum() * res * res),
                                centroid=[float(cx), float(cy), fl.z_floor]))
    return FloorLayout(fl.level, grid, idx, footprint, wall, edf, labels, rooms)


def _wall_map(xyz: np.ndarray, grid: BevGrid, fl: FloorInterval, cfg: RoomsConfig) -> np.ndarray:
    """Columns whose points cover at least `wall_min_height` of the floor-to-ceiling band."""
    lo, hi = fl.z_floor + cfg.wall_band[0], fl.z_ceiling - cfg.wall_band[1]
    step = max(cfg.resolution, 0.1)
    n_bins = max(1, int(np.ceil((hi - lo) / step)))
    band = xyz[(xyz[:, 2] >= lo) & (xyz[:, 2] < hi)]
    rows, cols = grid.cells(band[:, :2])
    zbin = np.minimum(((band[:, 2] - lo) / step).astype(np.int64), n_bins - 1)
    cell = rows * grid.shape[1] + cols
    occupied = np.unique(cell * n_bins + zbin) // n_bins        # one entry per (cell, bin)
    cover = np.bincount(occupied, minlength=grid.shape[0] * grid.shape[1]) / n_bins
    wall = cover.reshape(grid.shape) >= cfg.wall_min_height
    # a wall seen from one side only is one cell thick; close pinholes along it
    return ndimage.binary_closing(wall, structure=np.ones((3, 3)))


def _watershed_rooms(edf: np.ndarray, free: np.ndarray, cfg: RoomsConfig) -> np.ndarray:
    """Watershed of -EDF from Otsu seeds; regions below `min_room_area` join a neighbour."""
    if free.sum() == 0:
        return np.zeros(edf.shape, dtype=np.int64)
    values = edf[free]
    tau = threshold_otsu(values) if values.min() < values.max() else 0.0
    # hysteresis: a seed is a component of EDF > low holding a cell above tau, so a corridor
    # whose EDF hovers around tau stays one seed, while a doorway (EDF = half its width) cuts
    low = min(tau, max(cfg.seed_low * tau, cfg.door_width / 2))
    seeds, _ = ndimage.label(apply_hysteresis_threshold(edf, low, tau))
    labels = watershed(-edf, seeds, mask=free)
    # free space no seed reached (a closed-off niche) becomes its own region
    rest, n_rest = ndimage.label(free & (labels == 0))
    labels[rest > 0] = rest[rest > 0] + labels.max()
    labels = _merge_open(labels, edf, cfg)
    return _merge_small(labels, edf, cfg.min_room_area / cfg.resolution ** 2, cfg.door_width / 2)


def _merge_open(labels: np.ndarray, edf: np.ndarray, cfg: RoomsConfig) -> np.ndarray:
    """Join neighbouring regions whose shared boundary is no constriction: its saddle (the
    largest EDF along it) is wider than a door and nearly as wide as the narrower region's
    interior (a corridor split by noise), unlike a doorway (EDF half the door's width)."""
    n = int(labels.max())
    if n < 2:
        return labels
    peak = ndimage.maximum(edf, labels, index=np.arange(n + 1))
    saddle: dict[tuple[int, int], float] = {}
    for a, b, ea, eb in ((labels[:, :-1], labels[:, 1:], edf[:, :-1], edf[:, 1:]),
                         (labels[:-1, :], labels[1:, :], edf[:-1, :], edf[1:, :])):
        touch = (a != b) & (a > 0) & (b > 0)
        for i, j, e in zip(a[touch], b[touch], np.minimum(ea[touch], eb[touch])):
            key = (min(i, j), max(i, j))
            saddle[key] = max(saddle.get(key, 0.0), float(e))
    parent = np.arange(n + 1)

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for (i, j), e in saddle.items():
        if e >= cfg.door_width / 2 and e >= cfg.open_ratio * min(peak[i], peak[j]):
            parent[root(i)] = root(j)
    return np.array([root(i) for i in range(n + 1)])[labels]


def _merge_small(labels: np.ndarray, edf: np.ndarray, min_cells: float, min_peak: float) -> np.ndarray:
    """Join each region smaller than `min_cells`, or nowhere wider than a door (EDF peak below
    `min_peak`: a strip along a counter, not a room), to the neighbour it borders most (through
    a one-cell gap, e.g. a thin wall), or drop it when it has none; renumber 1..K."""
    labels = labels.copy()
    while True:
        ids = np.arange(labels.max() + 1)
        sizes = np.bincount(labels.ravel(), minlength=len(ids))
        peaks = ndimage.maximum(edf, labels, index=ids)
        small = [k for k in np.argsort(sizes) if k > 0 and sizes[k] > 0
                 and (sizes[k] < min_cells or peaks[k] < min_peak)]
        if not small or (len(small) == 1 and (sizes[1:] > 0).sum() == 1):
            break                       # a lone region stays, however narrow
        k = small[0]
        ring = ndimage.binary_dilation(labels == k, structure=np.ones((3, 3)), iterations=2)
        around = labels[ring & (labels != k) & (labels > 0)]
        labels[labels == k] = Counter(around.tolist()).most_common(1)[0][0] if len(around) else 0
    _, dense = np.unique(labels, return_inverse=True)
    dense = dense.reshape(labels.shape)
    return dense if labels.min() == 0 else dense + 1


def _absorb_walls(labels: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Footprint cells without a room (walls) take the label of the nearest room cell."""
    if labels.max() == 0:
        return labels
    _, (r, c) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
    out = labels[r, c]
    out[~footprint] = 0
    return out


def _outline(mask: np.ndarray, grid: BevGrid, tolerance: float) -> list[list[float]]:
    """Simplified outer boundary of the mask's largest component, in world (x, y)."""
    comp, n = ndimage.label(mask)
    if n > 1:
        mask = comp == (np.argmax(np.bincount(comp.ravel())[1:]) + 1)
    contours = find_contours(np.pad(mask, 1).astype(np.float64), 0.5)
    ring = max(contours, key=len) - 1.0 + 0.5        # undo the pad; cell centres at +0.5
    ring = approximate_polygon(ring, tolerance / grid.resolution)
    xy = grid.to_world(ring[:, 0], ring[:, 1])
    return [[float(x), float(y)] for x, y in xy[:-1]]


# --- labels and captions ---------------------------------------------------------------------

# Object category -> (room type, evidence weight). A room is the type its contents vote for
# most; unambiguous fixtures weigh more than furniture found in several room types (chairs
# stand round dining tables, but also at desks: two of them outvote a shelf, a desk outvotes
# them, and a dining room whose table was not built is still one). Labels are
# matched on their last word too ("swivel chair" -> "chair"); NYU40 spellings included.
ROOM_EVIDENCE: dict[str, tuple[str, float]] = {
    "bed": ("bedroom", 3), "nightstand": ("bedroom", 2), "wardrobe": ("bedroom", 1.5),
    "dresser": ("bedroom", 1.5), "pillow": ("bedroom", 0.5),
    "toilet": ("bathroom", 3), "bathtub": ("bathroom", 3), "shower": ("bathroom", 3),
    "shower curtain": ("bathroom", 3), "sink": ("bathroom", 1), "towel": ("bathroom", 1),
    "refrigerator": ("kitchen", 3), "refridgerator": ("kitchen", 3), "stove": ("kitchen", 3),
    "oven": ("kitchen", 3), "counter": ("kitchen", 1.5), "microwave": ("kitchen", 2),
    "sofa": ("living room", 3), "couch": ("living room", 3), "armchair": ("living room", 1.5),
    "tv": ("living room", 1.5), "television": ("living room", 1.5), "tv stand": ("living room", 1.5),
    "coffee table": ("living room", 2),
    "dining table": ("dining room", 3), "chair": ("dining room", 0.75),
    "desk": ("study", 2), "office chair": ("study", 1), "bookshelf": ("study", 1.5), "shelf": ("study", 1), "books": ("study", 1),
}
HALLWAY_MAX_WIDTH = 1.6    # metres; a room no wider than this is a hallway...
STRONG_EVIDENCE = 3        # ...unless its contents vote this much for a type (a bed, a toilet)


def describe_rooms(rooms: list[RoomRegion], layouts: list[FloorLayout],
                   contents: list[list[str]], vocabulary: tuple[str, ...],
                   embedder=None) -> str:
    """Set each room's label and caption; returns how ("zero-shot", "contents", "none").

    With an image-tower embedder and room embeddings, the label is the vocabulary entry whose
    text embedding is nearest (zero-shot). Otherwise, with labelled objects in the rooms
    (`contents[i]` = labels of room i's objects), the caption lists them and the label follows
    `ROOM_EVIDENCE` (a narrow room is a hallway unless its contents say strongly otherwise). Otherwise rooms stay unlabelled.
    """
    if embedder is not None and getattr(embedder, "has_image_tower", False) and rooms and \
            all(r.embedding is not None for r in rooms):
        text = embedder.embed_text([f"a photo of a {name}" for name in vocabulary])
        for room, inside in zip(rooms, contents):
            room.label = vocabulary[int(np.argmax(text @ room.embedding))]
            room.caption = caption(inside, room.label)
        return "zero-shot"
    if not any(contents):
        return "none"
    for room, inside in zip(rooms, contents):
        room.label = room_type(inside, room_width(room, layouts[room.floor]))
        room.caption = caption(inside, room.label)
    return "contents"


def room_width(room: RoomRegion, layout: FloorLayout) -> float:
    """Twice the radius of the widest disc inside the room's own free cells (metres; the
    radius ends at the first cell outside, half a cell before its centre). The floor's EDF is
    not used: where doorways face each other across a corridor, the nearest walls from the
    corridor's centre are the door jambs, so its EDF peaks above half the corridor's width
    there, while the room's own region ends at its doorways."""
    free = room.mask & layout.footprint & ~layout.wall
    if not free.any():
        return 0.0
    rows, cols = np.nonzero(free)
    crop = np.pad(free[rows.min():rows.max() + 1, cols.min():cols.max() + 1], 1)
    return (2 * float(ndimage.distance_transform_edt(crop).max()) - 1) * layout.grid.resolution


def room_type(labels: list[str], width: float) -> str | None:
    votes: Counter[str] = Counter()
    for label in labels:
        key = label.lower().strip()
        hit = ROOM_EVIDENCE.get(key) or ROOM_EVIDENCE.get(key.split(" ")[-1])
        if hit:
            votes[hit[0]] += hit[1]
    best = votes.most_common(1)[0] if votes else None
    if width <= HALLWAY_MAX_WIDTH and (best is None or best[1] < STRONG_EVIDENCE):
        return "hallway"     # a corridor with a shelf or a plant in it is still a corridor
    return best[0] if best else None


IGNORED_IN_CAPTIONS = {"wall", "floor", "ceiling", "otherstructure", "otherfurniture", "otherprop",
                       "unannotated", "none"}


def caption(labels: list[str], kind: str | None) -> str | None:
    """'a bedroom with a bed, a wardrobe and a desk' (each category once, most frequent first)."""
    names = [n for n, _ in Counter(l for l in labels if l and l not in IGNORED_IN_CAPTIONS).most_common()]
    head = f"a {kind}" if kind else "a room"
    if not names:
        return head if kind else None
    items = [n if _plural(n) else f"{_article(n)} {n}" for n in names[:6]]
    listed = items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]
    return f"{head} with {listed}"


def _plural(noun: str) -> bool:
    """NYU40 has plural names ('shelves', 'blinds', 'books'): no article for those."""
    return noun.endswith("s") and not noun.endswith(("ss", "us", "is"))


def _article(noun: str) -> str:
    return "an" if noun[0] in "aeiou" else "a"


# --- evaluation -------------------------------------------------------------------------------

def match_rooms(predicted: list[list[list[float]]], truth: list[list[list[float]]],
                resolution: float = 0.05) -> np.ndarray:
    """BEV IoU of each ground-truth polygon with its Hungarian-matched predicted polygon (0 when
    unmatched); polygons are [[x, y], ...] in one floor's coordinates."""
    from scipy.optimize import linear_sum_assignment
    from skimage.draw import polygon as fill

    every = np.concatenate([np.asarray(p, float) for p in predicted + truth])
    grid = BevGrid.around(every, resolution, margin=resolution)

    def raster(poly) -> np.ndarray:
        p = (np.asarray(poly, float) - grid.origin) / resolution
        mask = np.zeros(grid.shape, bool)
        mask[fill(p[:, 1], p[:, 0], grid.shape)] = True
        return mask

    pred, gt = [raster(p) for p in predicted], [raster(p) for p in truth]
    iou = np.array([[(a & b).sum() / max(1, (a | b).sum()) for b in pred] for a in gt]).reshape(len(gt), len(pred))
    out = np.zeros(len(gt))
    if iou.size:
        rows, cols = linear_sum_assignment(-iou)
        out[rows] = iou[rows, cols]
    return out
