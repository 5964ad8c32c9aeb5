"""Values derived from a committed scene version (nav graphs, ...), computed once per
database handle: a committed version never changes, so nothing derived from it goes stale.
Entries of a scene are dropped when the scene or a version of it is deleted (its id and
version numbers may be given out again). Each kind of value (`what`, or its first item: nav
graphs, vector matrices, HQL snapshots) keeps its own `capacity` most recently used entries,
so one kind never evicts another."""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Callable, Hashable


class DerivedCache:
    def __init__(self, capacity: int = 64) -> None:
        self.capacity = capacity
        self._values: OrderedDict[tuple, Any] = OrderedDict()
        self._by_kind: dict[Hashable, OrderedDict[tuple, None]] = {}  # each kind's keys, LRU
        self._lock = threading.Lock()
        self._building: dict[tuple, threading.Lock] = {}

    def get(self, scene_id: int, version: int, what: Hashable, build: Callable[[], Any]):
        """The value `what` of (scene_id, version), built by `build()` on first use (by one
        thread; concurrent callers wait for it)."""
        key = (int(scene_id), int(version), what)
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                self._by_kind[_kind(what)].move_to_end(key)
                return self._values[key]
            gate = self._building.setdefault(key, threading.Lock())
        with gate:
            with self._lock:
                if key in self._values:
                    return self._values[key]
            try:
                value = build()
            finally:
                with self._lock:
                    self._building.pop(key, None)
            with self._lock:
                self._store(key, value)
            return value

    def _store(self, key: tuple, value: Any) -> None:
        """Keep `value` (the caller holds the lock), evicting the oldest of its kind."""
        self._values[key] = value
        self._values.move_to_end(key)
        same = self._by_kind.setdefault(_kind(key[2]), OrderedDict())
        same[key] = None
        same.move_to_end(key)
        while len(same) > self.capacity:                        # oldest first
            del self._values[same.popitem(last=False)[0]]

    def peek(self, scene_id: int, version: int, what: Hashable) -> Any:
        """The value if it has been built, else None (builds nothing)."""
        with self._lock:
            return self._values.get((int(scene_id), int(version), what))

    def put(self, scene_id: int, version: int, what: Hashable, value: Any) -> None:
        """Store a value known for (scene_id, version), e.g. one an update carried over
        unchanged from the version it followed."""
        with self._lock:
            self._store((int(scene_id), int(version), what), value)

    def forget(self, scene_id: int, version: int | None = None) -> None:
        with self._lock:
            for key in [k for k in self._values if k[0] == scene_id
                        and (version is None or k[1] == version)]:
                del self._values[key]
                del self._by_kind[_kind(key[2])][key]


def _kind(what: Hashable) -> Hashable:
    return what[0] if isinstance(what, tuple) and what else what
