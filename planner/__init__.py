"""HeroDB planner: pure algorithms over arrays and graphs (no I/O, no database).

Raster convention (every module): a BEV raster `grid[r, c]` with `resolution` metres per cell
and `origin = (x0, y0)` has the centre of cell (r, c) at world
x = x0 + (c + 0.5) * resolution, y = y0 + (r + 0.5) * resolution.
"""
from .errors import PlanDeadline, PlannerInputError
from .navgraph import NavGraph
from .paths import Interaction, PathResult, plan

__all__ = ["NavGraph", "plan", "PathResult", "Interaction", "PlannerInputError", "PlanDeadline"]
