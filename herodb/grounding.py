"""Room-then-object grounding of instructions like "find the bowl on the table in the kitchen".

The instruction is split into a target phrase and a room phrase (the text after the last
"in the"/"inside the"/"in a"); rooms are ranked by similarity to the room phrase (a room
labelled with the phrase itself matches fully, and rooms sharing a label match alike: two
bedrooms are both "the bedroom", however their views differ), then objects
inside the best rooms by similarity to the target phrase. An object's score is its own
similarity (cosine mapped to [0, 1]) times its room's weight exp((cos_room - cos_best) / T):
1 for the best room, falling off with how much worse a room matches, so a near-tie between
rooms keeps both in play while a clearly wrong room cannot win on object similarity alone.

Structure segments (walls, floors, ceilings, door frames, ...) are never returned unless the
target phrase names structure ("the wall behind the sofa")."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from herodb.errors import InvalidArgument

if TYPE_CHECKING:
    from herodb.scene import Scene

_LEAD = re.compile(r"^\s*(please\s+)?((go|walk|navigate|move|head)\s+(to|towards)|find|locate|"
                   r"search\s+for|look\s+for|bring\s+me|fetch|get|where\s+is|show\s+me)\s+",
                   re.IGNORECASE)
_ROOM = re.compile(r"\s+(?:in|inside|within|of)\s+(?:the|a|an|my|our)\s+(?P<room>[^,.;]+?)\s*[.!?]?$",
                   re.IGNORECASE)


@dataclass
class RoomHit:
    room_id: int
    label: str | None
    score: float


@dataclass
class ObjectHit:
    object_id: int
    room_id: int | None
    label: str | None
    centroid: list[float]
    score: float            # combined room x object score
    object_score: float


@dataclass
class GroundResult:
    target: str             # the object phrase
    room_phrase: str | None
    rooms: list[RoomHit] = field(default_factory=list)
    objects: list[ObjectHit] = field(default_factory=list)


def split_instruction(text: str) -> tuple[str, str | None]:
    """("bowl on the dining table", "main hall") from "Find the bowl on the dining table in
    the main hall"."""
    body = _LEAD.sub("", text.strip())
    m = _ROOM.search(body)
    target, room = (body[:m.start()], m.group("room")) if m else (body, None)
    target = re.sub(r"^(the|a|an)\s+", "", target.strip(), flags=re.IGNORECASE)
    return target.strip(" .?!") or body, room


ROOM_TEMPERATURE = 0.05
STRUCTURE = frozenset({"wall", "floor", "ceiling", "door frame", "doorframe", "stairs", "staircase",
                       "railing", "beam", "otherstructure"})


def is_structure(label: str | None) -> bool:
    return (label or "").strip().lower() in STRUCTURE


def asks_for_structure(target: str) -> bool:
    """Whether the target phrase names structure (word-wise, plurals too)."""
    words = re.findall(r"[a-z]+", target.lower())
    text = " ".join(w[:-1] if w.endswith("s") and w[:-1] in STRUCTURE else w for w in words)
    return any(re.search(rf"\b{re.escape(s)}\b", text) for s in STRUCTURE)


def _unit(cos: float) -> float:
    return (float(cos) + 1.0) / 2.0


def _objects(scene: "Scene") -> tuple[list[dict], dict[int, dict]]:
    """The version's objects (id, room, label, centroid) and the same by id, read once per
    committed version (shared: never modify them)."""
    def read() -> tuple[list[dict], dict[int, dict]]:
        rows = scene.table("objects").select(["object_id", "room_id", "label", "centroid"]
                                             ).to_pylist()
        return rows, {o["object_id"]: o for o in rows}
    return scene.db.derived.get(scene.scene_id, scene.version, "ground_objects", read)


def _rank_rooms(scene: "Scene", phrase: str, space: str | None) -> list[tuple[int, str | None, float]]:
    """Every room with a vector as (room id, label, score), best first. Score: 1 for a room
    whose label is the phrase itself, else its vector's cosine to the phrase; rooms sharing a
    label then share the best score among them (two bedrooms are both "the bedroom", however
    their views differ)."""
    hits = scene.search(phrase, layer="room", k=max(scene.counts()["rooms"], 1), space=space)
    key = _words(phrase)
    rooms = [(rid, label, 1.0 if label and _words(label) == key else float(s))
             for rid, label, s in zip(hits.column("node_id").to_pylist(),
                                      hits.column("label").to_pylist(),
                                      hits.column("score").to_pylist())]
    best: dict[str, float] = {}
    for _, label, s in rooms:
        if label:
            best[_words(label)] = max(best.get(_words(label), s), s)
    out = [(rid, label, best[_words(label)] if label else s) for rid, label, s in rooms]
    return sorted(out, key=lambda t: -t[2])


def _words(text: str) -> str:
    return " ".join(re.findall(r"[a-z0-9]+", text.lower()))


def ground(scene: "Scene", text: str, *, k_rooms: int = 3, k_objects: int = 5,
           space: str | None = None) -> GroundResult:
    if not text or not text.strip():
        raise InvalidArgument("the instruction is empty", field="text")
    target, room_phrase = split_instruction(text)
    result = GroundResult(target, room_phrase)
    objects, by_id = _objects(scene)
    room_score: dict[int | None, float] = {}
    if room_phrase:
        ranked_rooms = _rank_rooms(scene, room_phrase, space)[:k_rooms]
        best = max((s for _, _, s in ranked_rooms), default=0.0)
        for rid, label, s in ranked_rooms:
            result.rooms.append(RoomHit(rid, label, s))
            room_score[rid] = math.exp((s - best) / ROOM_TEMPERATURE)
    structure_ok = asks_for_structure(target)
    candidates = [o["object_id"] for o in objects
                  if (not room_score or o["room_id"] in room_score)
                  and (structure_ok or not is_structure(o["label"]))]
    if not candidates:
        return result
    scores = scene.similarity(target, candidates, space=space)
    ranked = []
    for oid, s in scores.items():
        o = by_id[oid]
        combined = _unit(s) * room_score.get(o["room_id"], 1.0)
        ranked.append(ObjectHit(oid, o["room_id"], o["label"], list(o["centroid"]), combined,
                                float(s)))
    ranked.sort(key=lambda h: -h.score)
    result.objects = ranked[:k_objects]
    return result
