"""DerivedCache: built once per key, least recently used evicted per kind of value."""
from __future__ import annotations

from herodb.derived import DerivedCache


def test_each_kind_keeps_its_own_capacity():
    cache = DerivedCache(capacity=2)
    built: list = []

    def get(version: int, what):
        return cache.get(1, version, what, lambda: built.append((version, what)) or version)

    get(1, "nav_graph")
    for v in range(1, 6):                  # five HQL snapshots do not evict the nav graph
        get(v, "hql")
    get(1, ("matrix", "m"))
    get(2, ("matrix", "other"))            # the same kind: matrices
    n = len(built)
    assert get(1, "nav_graph") == 1 and len(built) == n
    assert get(5, "hql") == 5 and get(4, "hql") == 4 and len(built) == n
    get(1, "hql")                          # evicted (only the newest two kept): rebuilt
    assert len(built) == n + 1
    get(1, ("matrix", "m"))
    assert len(built) == n + 1


def test_forget_drops_a_scene_or_one_version():
    cache = DerivedCache()
    for v in (1, 2):
        cache.get(7, v, "hql", lambda: object())
    first = cache.get(7, 1, "hql", lambda: "new")
    cache.forget(7, 2)
    assert cache.get(7, 1, "hql", lambda: "new") is first
    assert cache.get(7, 2, "hql", lambda: "new") == "new"
    cache.forget(7)
    assert cache.get(7, 1, "hql", lambda: "newer") == "newer"
