"""Procedural houses with known ground truth: generation, scan trajectories, rendering, and the
`synthetic` scene source (registered on import)."""
from .ground_truth import connectivity, export_ground_truth, free_space, load, save
from .house import generate_house
from .model import Door, Floor, Furniture, House, Obstacle, Room, Stair, Surface
from .source import SyntheticSource, open_synthetic
from .trajectory import scan_trajectory

__all__ = ["generate_house", "export_ground_truth", "free_space", "connectivity", "save", "load",
           "scan_trajectory", "SyntheticSource", "open_synthetic", "House", "Room", "Door", "Stair",
           "Floor", "Surface", "Furniture", "Obstacle"]
