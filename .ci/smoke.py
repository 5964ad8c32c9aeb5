"""Smoke test of an installed herodb wheel, run by that environment's python from outside the
source tree: every step is the `herodb` command a user would type.

    python .ci/smoke.py WORKDIR CONNECTIVITY_JSON [CLIENT_PYTHON]

Ingest a connectivity graph, HQL, SQL, a path, export/import, then serve the database: an
embedded open names the server holding it, and the CLI, `herodb.connect` and (with
CLIENT_PYTHON, a client-only environment) `.ci/client_smoke.py` ask it."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

BIN = Path(sys.executable).parent


def herodb(*args: str, ok: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(BIN / "herodb"), *args], capture_output=True, text=True,
                          timeout=600, stdin=subprocess.DEVNULL)
    if ok and proc.returncode != 0:
        sys.exit(f"FAILED herodb {' '.join(args)}\n{proc.stdout}\n{proc.stderr}")
    return proc


def as_json(*args: str):
    return json.loads(herodb(*args, "--format", "json").stdout)


def check(condition: bool, what: str) -> None:
    print(("ok   " if condition else "FAIL ") + what, flush=True)
    if not condition:
        sys.exit(1)


def main() -> int:
    work, graph = Path(sys.argv[1]), Path(sys.argv[2]).resolve()
    client_python = sys.argv[3] if len(sys.argv) > 3 else None
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    os.chdir(work)                              # nothing importable from the source tree
    import herodb as pkg
    check(str(BIN.parent) in pkg.__file__, f"herodb imported from the install ({pkg.__file__})")
    check(herodb("--version").stdout.startswith("herodb "), "herodb --version")

    db, db2 = str(work / "db"), str(work / "db2")
    out = as_json("ingest", str(graph), "--db", db, "--scene", "b",
                  "--source-format", "mp3d-connectivity")
    check(out["version"] == 1 and out["navnodes"] > 10, f"ingest: {out['navnodes']} nav nodes")
    [info] = as_json("scenes", "--db", db)
    check(info["name"] == "b", "scenes")
    [row] = as_json("query", "--db", db, "USE SCENE b MATCH (n:NavNode) RETURN count(*) AS n")
    check(row["n"] == out["navnodes"], "HQL query (grammar shipped in the wheel)")
    ends = as_json("sql", "--db", db, "SELECT navnode_id FROM navnodes ORDER BY navnode_id")
    check(len(ends) == out["navnodes"], "SQL")
    path = as_json("path", "--db", db, "--scene", "b", "--from", str(ends[0]["navnode_id"]),
                   "--to", str(ends[-1]["navnode_id"]))
    check(path["reachable"] and path["length"] > 0, f"path: {path['length']:.1f} m")
    herodb("export", "b", str(work / "bundle"), "--db", db)
    herodb("import", str(work / "bundle"), "--db", db2, "--scene", "copy")
    [copy] = as_json("scenes", "--db", db2)
    check(copy["name"] == "copy" and copy["navnodes"] == out["navnodes"], "export / import")
    check(herodb("scenes", "--db", str(work / "typo"), ok=False).returncode == 2
          and not (work / "typo").exists(), "a mistyped --db is refused, not created")

    server = subprocess.Popen([str(BIN / "herodb"), "serve", "--db", db, "--port", "0"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = server.stdout.readline()
        check(line.startswith("herodb serving on 127.0.0.1:"), f"serve: {line.strip()}")
        address = line.split()[-1]
        locked = herodb("scenes", "--db", db, ok=False)
        check(locked.returncode == 2 and f"--server {address}" in locked.stderr,
              "a locked database names its server")
        [remote] = as_json("query", "--server", address,
                           "USE SCENE b MATCH (n:NavNode) RETURN count(*) AS n")
        check(remote == row, "HQL through --server")
        with pkg.connect(f"grpc://{address}") as conn:
            hops = conn.scene("b").plan_path(ends[0]["navnode_id"], ends[-1]["navnode_id"])
        check(abs(hops.length - path["length"]) < 1e-9, "herodb.connect(grpc://...) plan_path")
        if client_python:
            proc = subprocess.run([client_python, str(Path(__file__).with_name(
                "client_smoke.py")), address, str(path["length"])], timeout=120)
            check(proc.returncode == 0, "client-only environment against the server")
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    check(server.returncode == 0 and not (Path(db) / "server.json").exists(),
          "server stopped cleanly and withdrew server.json")
    print("wheel smoke test: all passed")
    return 0


if __name__ == "__main__":
    t0 = time.perf_counter()
    rc = main()
    print(f"({time.perf_counter() - t0:.0f} s)")
    sys.exit(rc)
