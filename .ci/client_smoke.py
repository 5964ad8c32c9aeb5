"""The herodb-client distribution alone (no herodb, no pyarrow unless installed) against a
running server. Run by the client-only environment's python:

    python .ci/client_smoke.py HOST:PORT EXPECTED_PATH_LENGTH"""
from __future__ import annotations

import importlib.util
import sys

from herodb_client import Client, HeroDBClientError


def main() -> int:
    address, expected = sys.argv[1], float(sys.argv[2])
    assert importlib.util.find_spec("herodb") is None, "herodb must not be installed here"
    with Client(address, timeout=30) as c:
        [scene] = c.list_scenes()
        nodes = c.list_nodes(scene.name, "navnode")
        ids = sorted(n.id for n in nodes)
        path = c.plan_path(scene.name, ids[0], ids[-1])
        assert path.reachable and abs(path.length - expected) < 1e-9, path
        if importlib.util.find_spec("pyarrow") is None:
            try:
                c.sql("SELECT 1")
            except ImportError as exc:
                assert "herodb-client[arrow]" in str(exc)
            else:
                raise AssertionError("sql without pyarrow should ask for the extra")
        else:
            table = c.sql("SELECT count(*) AS n FROM navnodes")
            assert table.to_pylist() == [{"n": len(nodes)}]
        try:
            c.get_scene("no-such-scene")
        except HeroDBClientError as exc:
            assert exc.code.name == "NOT_FOUND"
    print(f"client-only: {len(nodes)} nav nodes, path {path.length:.1f} m "
          f"({'with' if importlib.util.find_spec('pyarrow') else 'without'} pyarrow)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
