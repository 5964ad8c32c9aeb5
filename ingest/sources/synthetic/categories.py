"""Category ids and colours of everything a procedural house contains.

Id 0 means "nothing" (a ray that hit no surface). Structural surfaces (walls, floors, ceilings,
stairs, railings) have category ids but instance id 0; furniture and obstacles have both.
"""
from __future__ import annotations

STRUCTURE = ("wall", "floor", "ceiling", "stairs", "railing")
FURNITURE = ("bed", "nightstand", "wardrobe", "desk", "chair", "shelf", "toilet", "sink",
             "bathtub", "refrigerator", "counter", "stove", "sofa", "armchair", "tv stand", "tv",
             "coffee table", "dining table", "cabinet", "plant")
# The paper's four movable obstacle kinds, and fixed objects that look like them.
OBSTACLES = ("carton", "screen", "trolley", "ball")
LOOKALIKES = ("storage box", "pillar", "heavy cabinet")

NAMES: tuple[str, ...] = ("none",) + STRUCTURE + FURNITURE + OBSTACLES + LOOKALIKES
CATEGORY_ID: dict[str, int] = {name: i for i, name in enumerate(NAMES)}
LABEL_NAMES: dict[int, str] = dict(enumerate(NAMES))

ROOM_TYPES = ("living room", "kitchen", "bedroom", "bathroom", "dining room", "study", "hallway")

# Base RGB colours in [0, 1]; each instance picks one and jitters it slightly.
COLOURS: dict[str, tuple[tuple[float, float, float], ...]] = {
    "bed": ((0.85, 0.85, 0.9), (0.55, 0.65, 0.8), (0.8, 0.7, 0.6)),
    "nightstand": ((0.55, 0.4, 0.25), (0.9, 0.9, 0.88)),
    "wardrobe": ((0.6, 0.45, 0.3), (0.92, 0.92, 0.9), (0.35, 0.3, 0.28)),
    "desk": ((0.65, 0.5, 0.35), (0.95, 0.95, 0.95), (0.2, 0.2, 0.22)),
    "chair": ((0.2, 0.2, 0.22), (0.7, 0.2, 0.2), (0.55, 0.4, 0.25)),
    "shelf": ((0.6, 0.45, 0.3), (0.95, 0.95, 0.95), (0.25, 0.25, 0.25)),
    "toilet": ((0.97, 0.97, 0.97),),
    "sink": ((0.95, 0.95, 0.97), (0.8, 0.8, 0.82)),
    "bathtub": ((0.97, 0.97, 0.97),),
    "refrigerator": ((0.9, 0.9, 0.92), (0.7, 0.72, 0.75), (0.15, 0.15, 0.15)),
    "counter": ((0.4, 0.4, 0.42), (0.85, 0.82, 0.75), (0.6, 0.45, 0.3)),
    "stove": ((0.2, 0.2, 0.2), (0.85, 0.85, 0.85)),
    "sofa": ((0.35, 0.4, 0.55), (0.55, 0.55, 0.5), (0.6, 0.3, 0.25), (0.3, 0.45, 0.35)),
    "armchair": ((0.35, 0.4, 0.55), (0.7, 0.6, 0.45), (0.5, 0.25, 0.25)),
    "tv stand": ((0.25, 0.2, 0.18), (0.9, 0.9, 0.9)),
    "tv": ((0.05, 0.05, 0.06),),
    "coffee table": ((0.55, 0.4, 0.25), (0.3, 0.25, 0.2), (0.9, 0.9, 0.9)),
    "dining table": ((0.6, 0.45, 0.3), (0.9, 0.9, 0.88), (0.35, 0.25, 0.2)),
    "cabinet": ((0.6, 0.45, 0.3), (0.92, 0.92, 0.9), (0.4, 0.45, 0.5)),
    "plant": ((0.2, 0.55, 0.25), (0.3, 0.5, 0.2)),
    "carton": ((0.72, 0.55, 0.35), (0.65, 0.5, 0.32)),
    "screen": ((0.85, 0.8, 0.7), (0.35, 0.3, 0.3), (0.6, 0.65, 0.7)),
    "trolley": ((0.6, 0.62, 0.65), (0.2, 0.35, 0.6)),
    "ball": ((0.9, 0.3, 0.2), (0.2, 0.5, 0.85), (0.95, 0.8, 0.2)),
    # look-alikes take the colours of what they imitate
    "storage box": ((0.72, 0.55, 0.35), (0.68, 0.52, 0.33)),
    "pillar": ((0.8, 0.78, 0.74), (0.72, 0.55, 0.35)),
    "heavy cabinet": ((0.7, 0.55, 0.36), (0.55, 0.57, 0.6)),
}

FLOOR_COLOURS: dict[str, tuple[float, float, float]] = {
    "living room": (0.62, 0.48, 0.33), "kitchen": (0.78, 0.78, 0.74),
    "bedroom": (0.7, 0.56, 0.4), "bathroom": (0.75, 0.82, 0.86),
    "dining room": (0.58, 0.44, 0.3), "study": (0.5, 0.42, 0.36), "hallway": (0.66, 0.62, 0.56),
}
WALL_COLOURS = ((0.93, 0.91, 0.86), (0.9, 0.92, 0.93), (0.94, 0.9, 0.82), (0.88, 0.9, 0.86))
CEILING_COLOUR = (0.97, 0.97, 0.97)
STAIRS_COLOUR = (0.55, 0.42, 0.3)
RAILING_COLOUR = (0.3, 0.3, 0.32)
