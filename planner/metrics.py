"""Interactive-navigation metrics as the paper defines them (appendix 8).

- Success: the agent stops within 1.5 m (Euclidean) of the target.
- NE (navigation error): terminal Euclidean distance to the target, averaged over all tasks.
- SR: fraction of successful tasks.
- SPL: mean over all tasks of S_i * l_i / max(p_i, l_i) (l: shortest path length, p: executed).
- PL: executed path length averaged over the tasks that BOTH compared methods solved.
Rates are fractions in [0, 1]; the paper prints them times 100.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

SUCCESS_RADIUS = 1.5


def path_length(waypoints: np.ndarray) -> float:
    """Length of a polyline (N x 2 or N x 3)."""
    w = np.asarray(waypoints, float)
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) if len(w) > 1 else 0.0


def navigation_error(final_position: np.ndarray, target: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(final_position, float) - np.asarray(target, float)))


def success(final_position: np.ndarray, target: np.ndarray, radius: float = SUCCESS_RADIUS) -> bool:
    return navigation_error(final_position, target) <= radius


def spl(successes: Sequence[bool], shortest: Sequence[float], executed: Sequence[float]) -> float:
    """Success weighted by path length over episodes (0 for no episode)."""
    s = np.asarray(successes, float)
    l = np.asarray(shortest, float)
    p = np.asarray(executed, float)
    if not (len(s) == len(l) == len(p)):
        raise ValueError("successes, shortest and executed must have one entry per episode")
    if not len(s):
        return 0.0
    if (l < 0).any() or (p < 0).any():
        raise ValueError("path lengths must be >= 0")
    denom = np.maximum(p, l)
    ratio = np.divide(l, denom, out=np.ones_like(l), where=denom > 0)
    return float(np.mean(s * ratio))


@dataclass
class Episode:
    task_id: str
    success: bool
    path_length: float        # executed (metres)
    shortest_length: float    # geodesic optimum l_i (metres)
    navigation_error: float   # terminal distance to the target (metres)


def episode(task_id: str, waypoints: np.ndarray, start: np.ndarray, target: np.ndarray,
            shortest_length: float, radius: float = SUCCESS_RADIUS) -> Episode:
    """Score one executed trajectory; an empty trajectory means the agent stayed at `start`."""
    w = np.asarray(waypoints, float).reshape(-1, len(target))
    final = w[-1] if len(w) else np.asarray(start, float)
    ne = navigation_error(final, target)
    return Episode(task_id, ne <= radius, path_length(w), float(shortest_length), ne)


@dataclass
class Summary:
    n: int
    sr: float
    spl: float
    ne: float
    pl: float                # over the tasks both methods solved (NaN if none)
    pl_tasks: int


def compare(baseline: Sequence[Episode], method: Sequence[Episode]) -> dict[str, Summary]:
    """SR, SPL, NE over all tasks of each method, PL over the tasks both solved; the two lists
    must cover the same task ids."""
    a = {e.task_id: e for e in baseline}
    b = {e.task_id: e for e in method}
    if set(a) != set(b) or len(a) != len(baseline) or len(b) != len(method):
        raise ValueError("baseline and method must hold the same unique task ids")
    both = [t for t in a if a[t].success and b[t].success]
    out = {}
    for name, eps in (("baseline", a), ("method", b)):
        es = list(eps.values())
        pl = float(np.mean([eps[t].path_length for t in both])) if both else math.nan
        out[name] = Summary(len(es), float(np.mean([e.success for e in es])) if es else 0.0,
                            spl([e.success for e in es], [e.shortest_length for e in es],
                                [e.path_length for e in es]),
                            float(np.mean([e.navigation_error for e in es])) if es else math.nan,
                            pl, len(both))
    return out
