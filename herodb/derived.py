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
        self._lock = threading.Lock()
        self._building: dict[tuple, threading.Lock] = {}

    def get(self, scene_id: int, version: int, what: Hashable, build: Callable[[], Any]):
        """The value `what` of (scene_id, version), built by `build()` on first use (by one
        thread; concurrent callers wait for it)."""
        key = (int(scene_id), int(version), what)
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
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
                self._values[key] = value
                same = [k for k in self._values if _kind(k[2]) == _kind(what)]
                for old in same[:max(0, len(same) - self.capacity)]:   # oldest first
                    del self._values[old]
            return value

    def forget(self, scene_id: int, version: int | None = None) -> None:
        with self._lock:
            for key in [k for k in self._values if k[0] == scene_id
                        and (version is None or k[1] == version)]:
                del self._values[key]


def _kind(what: Hashable) -> Hashable:
    return what[0] if isinstance(what, tuple) and what else what
