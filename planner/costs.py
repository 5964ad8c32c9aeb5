"""Interaction costs: what passing a movable obstacle costs, in length-equivalent metres.

A cost of c means the planner prefers moving the obstacle over any detour longer than c metres.
The defaults are rough time budgets: a robot walking at ~0.5 m/s spends t seconds to push,
roll or open the obstacle, so c ~ 0.5 * t, plus a margin for risk (things that can tip, break
or hurt someone cost more). Per-object overrides (a measured or client-given cost) win.

  ball 0.5      rolls aside on contact, no grasp needed (~1 s)
  carton 1.5    light, pushed aside in one motion (~3 s)
  box 1.5       same as carton
  door 2.0      approach, handle, swing, pass (~4 s; the door itself is no detour)
  chair 2.0     pushed or pulled aside, may need two moves
  stool 1.5     lighter than a chair
  bag 1.0       light, shoved or stepped around
  bin 1.5       light, tips: pushed slowly
  trolley 3.0   heavy but on wheels (~5 s) plus braking/steering margin
  cart 3.0      same as trolley
  screen 4.0    partition/monitor screen: tall, can tip, must be moved carefully (~8 s)
  curtain 1.0   pushed through
  other 5.0     unknown category: only worth it to save a real detour

The verifier's doubt is priced in: an obstacle that is movable with probability p costs c / p
(`expected_cost`), the cost of the push spread over the attempts that succeed. It is c when the
verdict is certain, and grows without bound as p falls: an obstacle judged fixed with low
confidence stays passable, but only a long detour makes the plan try it. A push that fails is
reported (`Scene.report_interaction`) and takes the obstacle out of the graph.
"""
from __future__ import annotations

import math

DEFAULT_COSTS: dict[str, float] = {
    "ball": 0.5, "carton": 1.5, "box": 1.5, "door": 2.0, "chair": 2.0, "stool": 1.5,
    "bag": 1.0, "bin": 1.5, "trolley": 3.0, "cart": 3.0, "screen": 4.0, "curtain": 1.0,
}
UNKNOWN_COST = 5.0
MIN_PROBABILITY = 1e-3     # P(movable) floor in expected_cost: keeps the cost finite

# label synonyms and plurals folded onto the table's categories
_ALIASES = {"cardboard box": "carton", "boxes": "box", "cartons": "carton", "balls": "ball",
            "doors": "door", "chairs": "chair", "trolleys": "trolley", "carts": "cart",
            "shopping cart": "cart", "hand truck": "trolley", "screens": "screen",
            "room divider": "screen", "partition": "screen", "trash can": "bin",
            "wastebasket": "bin", "office chair": "chair", "backpack": "bag"}


def category(label: str) -> str:
    """Normalised category of an object label ('Cardboard Box' -> 'carton')."""
    key = " ".join(str(label).lower().replace("_", " ").split())
    if key in DEFAULT_COSTS:
        return key
    if key in _ALIASES:
        return _ALIASES[key]
    last = key.split(" ")[-1] if key else ""
    return _ALIASES.get(last, last) if last else ""


def interaction_cost(label: str, override: float | None = None) -> float:
    """Cost of passing an obstacle with this label; a finite non-negative override wins."""
    if override is not None and not (isinstance(override, float) and math.isnan(override)):
        if not override >= 0 or math.isinf(override):
            raise ValueError(f"interaction cost override must be finite and >= 0, got {override!r}")
        return float(override)
    return DEFAULT_COSTS.get(category(label), UNKNOWN_COST)


def expected_cost(cost: float, probability: float) -> float:
    """Cost of passing an obstacle of interaction cost `cost` that is movable with `probability`
    (NaN: certain): cost / p, with p floored at MIN_PROBABILITY."""
    if math.isnan(probability):
        return cost
    if not 0 <= probability <= 1:
        raise ValueError(f"movability must be within 0..1, got {probability!r}")
    return cost / max(probability, MIN_PROBABILITY)
