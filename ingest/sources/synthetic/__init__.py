"""Procedural houses with known ground truth: generation, scan trajectories, rendering, and the
`synthetic` scene source."""
from .ground_truth import export_ground_truth, free_space, load, save
from .house import generate_house
from .model import Door, Floor, Furniture, House, Obstacle, Room, Stair, Surface

__all__ = ["generate_house", "export_ground_truth", "free_space", "save", "load", "House", "Room",
           "Door", "Stair", "Floor", "Surface", "Furniture", "Obstacle"]
