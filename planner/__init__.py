"""HeroDB planner: pure algorithms over arrays and graphs (no I/O, no database).

Raster convention (every module): a BEV raster `grid[r, c]` with `resolution` metres per cell
and `origin = (x0, y0)` has the centre of cell (r, c) at world
x = x0 + (c + 0.5) * resolution, y = y0 + (r + 0.5) * resolution.
"""
from .costs import DEFAULT_COSTS, interaction_cost
from .errors import PlanDeadline, PlannerInputError
from .kshell import hero_kshell_factor, kshell, kshell_iteration_factor
from .metrics import Episode, compare, navigation_error, path_length, spl, success
from .navgraph import NavGraph
from .paths import Interaction, PathResult, plan
from .refine import approach_goal, goal_links, raster_start_links, refine_path, start_links
from .traversability import (Candidate, MovabilityVerifier, TraversabilityResult, detour_saving,
                             traversability_update)
from .voronoi import voronoi_graph

__all__ = ["NavGraph", "plan", "PathResult", "Interaction", "PlannerInputError", "PlanDeadline",
           "voronoi_graph", "kshell", "kshell_iteration_factor", "hero_kshell_factor",
           "Candidate", "MovabilityVerifier", "TraversabilityResult", "traversability_update",
           "detour_saving", "refine_path", "approach_goal", "start_links", "raster_start_links", "goal_links", "DEFAULT_COSTS", "interaction_cost", "Episode",
           "compare", "navigation_error", "path_length", "spl", "success"]
