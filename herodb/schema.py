"""The DuckDB schema. Physical tables `store.<layer>_rows` hold every row once with its validity
range `[from_version, to_version)` (`OPEN` while still current), so a version that changes k rows
adds k rows. Views `store.<layer>` expand the ranges to one row per committed version (columns
scene_id, version, ...: every committed version readable exactly as it was), and views in `main`
with the same names show each scene's current version only (what SQL users want by default).
`schema_info.schema_version` is checked on open; older stores are migrated."""
from __future__ import annotations

import duckdb

from herodb.errors import FailedPrecondition

SCHEMA_VERSION = 4
OPEN = 2**31 - 1          # to_version of a row still valid in the newest version

# Layer tables, in dependency order. Every row also carries scene_id and version.
TABLES: dict[str, str] = {
    "buildings": """
        building_id BIGINT NOT NULL, name VARCHAR""",
    "floors": """
        floor_id BIGINT NOT NULL, building_id BIGINT NOT NULL, level INTEGER NOT NULL,
        z_floor DOUBLE NOT NULL, z_ceiling DOUBLE NOT NULL, name VARCHAR""",
    "rooms": """
        room_id BIGINT NOT NULL, floor_id BIGINT NOT NULL, label VARCHAR, caption VARCHAR,
        polygon DOUBLE[][] NOT NULL, area DOUBLE NOT NULL, centroid DOUBLE[] NOT NULL,
        z_min DOUBLE, z_max DOUBLE""",
    "objects": """
        object_id BIGINT NOT NULL, room_id BIGINT, floor_id BIGINT NOT NULL, label VARCHAR,
        caption VARCHAR, centroid DOUBLE[] NOT NULL, bbox_min DOUBLE[] NOT NULL,
        bbox_max DOUBLE[] NOT NULL, n_points BIGINT NOT NULL, color DOUBLE[],
        movable BOOLEAN NOT NULL, movability_score DOUBLE, movability_source VARCHAR,
        interaction_cost DOUBLE""",
    "navnodes": """
        navnode_id BIGINT NOT NULL, floor_id BIGINT NOT NULL, room_id BIGINT,
        x DOUBLE NOT NULL, y DOUBLE NOT NULL, z DOUBLE NOT NULL, kind VARCHAR NOT NULL,
        object_id BIGINT, clearance DOUBLE, name VARCHAR""",
    "edges": """
        src BIGINT NOT NULL, dst BIGINT NOT NULL, kind VARCHAR NOT NULL, length DOUBLE,
        cost DOUBLE, via_object BIGINT""",
    "frames": """
        frame_id BIGINT NOT NULL, timestamp DOUBLE, pose DOUBLE[] NOT NULL,
        intrinsics DOUBLE[] NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL,
        room_id BIGINT, visibility_weight DOUBLE""",
    "floor_maps": """
        floor_id BIGINT NOT NULL, resolution DOUBLE NOT NULL, origin_x DOUBLE NOT NULL,
        origin_y DOUBLE NOT NULL, height INTEGER NOT NULL, width INTEGER NOT NULL,
        occupancy BLOB NOT NULL, navigable BLOB NOT NULL, static BLOB""",
    # downsampled coloured points of one object, one room's structure (objects excluded) or
    # one floor's points outside every room: xyz float32 and rgb uint8, N x 3, row-major
    "points": """
        node_id BIGINT NOT NULL, layer VARCHAR NOT NULL, n_points BIGINT NOT NULL,
        xyz BLOB NOT NULL, rgb BLOB NOT NULL""",
}

# The layer tables of schema version 1 (what migration 1 -> 2 converts).
V1_TABLES = ("buildings", "floors", "rooms", "objects", "navnodes", "edges", "frames",
             "floor_maps")

# Layer columns that schema 4 changed, as schemas 1-3 had them (what migrations 1 -> 2 -> 3
# write before 3 -> 4 adds the rest).
COLUMNS_BEFORE_4 = {"floor_maps": """
        floor_id BIGINT NOT NULL, resolution DOUBLE NOT NULL, origin_x DOUBLE NOT NULL,
        origin_y DOUBLE NOT NULL, height INTEGER NOT NULL, width INTEGER NOT NULL,
        occupancy BLOB NOT NULL, navigable BLOB NOT NULL"""}

# Rows per layer table of each committed version, written with the version (what `scenes()`
# lists without counting validity ranges). Added within schema 3 (bundles are unaffected), so
# stores written before it get it on their first writable open (`ensure_version_rows`).
_VERSION_ROWS_DDL = """
CREATE TABLE IF NOT EXISTS store.version_rows (
    scene_id INTEGER NOT NULL, version INTEGER NOT NULL, table_name VARCHAR NOT NULL,
    rows BIGINT NOT NULL);"""

_META_DDL = f"""
CREATE SCHEMA IF NOT EXISTS store;
CREATE TABLE store.schema_info (key VARCHAR PRIMARY KEY, value VARCHAR NOT NULL);
CREATE TABLE store.scenes (
    scene_id INTEGER PRIMARY KEY, name VARCHAR NOT NULL UNIQUE, current_version INTEGER NOT NULL,
    last_version INTEGER NOT NULL, created_at TIMESTAMP NOT NULL, meta JSON);
CREATE TABLE store.scene_versions (
    scene_id INTEGER NOT NULL, version INTEGER NOT NULL, status VARCHAR NOT NULL,
    created_at TIMESTAMP NOT NULL, source VARCHAR, params JSON, stats JSON,
    embeddings JSON, changes JSON, PRIMARY KEY (scene_id, version));
INSERT INTO store.schema_info VALUES ('schema_version', '{SCHEMA_VERSION}');
INSERT INTO store.schema_info VALUES ('vector_ranges', '1');
""" + _VERSION_ROWS_DDL + """
INSERT INTO store.schema_info VALUES ('version_rows', '1');
"""

# node id column and label expression per layer, for the `nodes` view.
NODE_LAYERS = {
    "building": ("buildings", "building_id", "name", "NULL", "NULL", "NULL"),
    "floor": ("floors", "floor_id", "name", "floor_id", "NULL", "[NULL, NULL, z_floor]"),
    "room": ("rooms", "room_id", "label", "floor_id", "room_id", "centroid"),
    "object": ("objects", "object_id", "label", "floor_id", "room_id", "centroid"),
    "navnode": ("navnodes", "navnode_id", "kind", "floor_id", "room_id", "[x, y, z]"),
}


def _rows_ddl(name: str, columns: str | None = None) -> str:
    return (f"CREATE TABLE store.{name}_rows (scene_id INTEGER NOT NULL, "
            f"from_version INTEGER NOT NULL, to_version INTEGER NOT NULL, "
            f"{columns or TABLES[name]});")


def _views_ddl(tables=None) -> str:
    """The per-version and current-version views over the ranged tables."""
    parts = []
    current = ("JOIN store.scenes s ON t.scene_id = s.scene_id "
               "AND t.version = s.current_version")
    for name in tables or TABLES:
        parts.append(
            f"CREATE OR REPLACE VIEW store.{name} AS SELECT r.scene_id, v.version, "
            f"r.* EXCLUDE (scene_id, from_version, to_version) FROM store.{name}_rows r "
            "JOIN store.scene_versions v ON r.scene_id = v.scene_id "
            "AND r.from_version <= v.version AND v.version < r.to_version "
            "WHERE v.status = 'committed';")
        parts.append(f"CREATE OR REPLACE VIEW main.{name} AS SELECT t.* FROM store.{name} t "
                     f"{current};")
    parts.append(_nodes_view_ddl())
    return "\n".join(parts)


def _nodes_view_ddl() -> str:
    """`store.nodes`: the layers' ranged rows in one relation, expanded to versions by one join
    with scene_versions (a join per layer, through the layer views, took twice as long)."""
    unions = [
        f"SELECT scene_id, from_version, to_version, {idc} AS node_id, '{layer}' AS layer, "
        f"CAST({label} AS VARCHAR) AS label, CAST({fl} AS BIGINT) AS floor_id, "
        f"CAST({room} AS BIGINT) AS room_id, CAST({pos} AS DOUBLE[]) AS position "
        f"FROM store.{tab}_rows" for layer, (tab, idc, label, fl, room, pos) in NODE_LAYERS.items()]
    return ("CREATE OR REPLACE VIEW store.nodes AS SELECT r.scene_id, v.version, r.node_id, "
            "r.layer, r.label, r.floor_id, r.room_id, r.position FROM (" + " UNION ALL ".join(unions)
            + ") r JOIN store.scene_versions v ON r.scene_id = v.scene_id AND r.from_version <= "
            "v.version AND v.version < r.to_version WHERE v.status = 'committed';\n"
            "CREATE OR REPLACE VIEW main.nodes AS SELECT t.* FROM store.nodes t JOIN store.scenes s "
            "ON t.scene_id = s.scene_id AND t.version = s.current_version;\n"
            "INSERT OR REPLACE INTO store.schema_info VALUES ('nodes_view', '2');")


def _ddl() -> str:
    parts = [_META_DDL]
    parts.extend(_rows_ddl(name) for name in TABLES)
    parts.append("CREATE VIEW main.scenes AS SELECT * FROM store.scenes;")
    parts.append("CREATE VIEW main.scene_versions AS SELECT * FROM store.scene_versions;")
    parts.append(_views_ddl())
    return "\n".join(parts)


def _ranges_from_copies() -> str:
    """1 -> 2: every version was a full copy; each copy becomes valid for its own version only,
    except each scene's newest copy, which stays open for the next (delta) write."""
    parts = ["DROP VIEW IF EXISTS main.nodes; DROP VIEW IF EXISTS store.nodes;"]
    for name in V1_TABLES:
        parts.append(f"DROP VIEW IF EXISTS main.{name};")
        parts.append(_rows_ddl(name, COLUMNS_BEFORE_4.get(name)))
        parts.append(
            f"INSERT INTO store.{name}_rows SELECT t.scene_id, t.version, CASE WHEN t.version "
            f"= s.last_version THEN {OPEN} ELSE t.version + 1 END, t.* EXCLUDE (scene_id, "
            f"version) FROM store.{name} t JOIN store.scenes s USING (scene_id);")
        parts.append(f"DROP TABLE store.{name};")
    parts.append("DROP VIEW IF EXISTS main.scene_versions;")
    parts.append("ALTER TABLE store.scene_versions ADD COLUMN changes JSON;")
    parts.append("CREATE VIEW main.scene_versions AS SELECT * FROM store.scene_versions;")
    parts.append(_views_ddl(V1_TABLES))
    return "\n".join(parts)


# Migrations from an older schema version to the next one: {old_version: ddl}.
# 2 -> 3: the `points` table (stored geometry); versions written before it have no points.
# 3 -> 4: floor maps gain `static` (the structure's blocked cells), null in rows written
# before it (updates then free footprints by the older, conservative rule).
MIGRATIONS: dict[int, str] = {1: _ranges_from_copies(),
                              2: _rows_ddl("points") + "\n" + _views_ddl(("points",)),
                              3: "ALTER TABLE store.floor_maps_rows ADD COLUMN IF NOT EXISTS static BLOB;\n"
                                 + _views_ddl(("floor_maps",))}


def ensure_schema(con: duckdb.DuckDBPyConnection, path: str, read_only: bool = False) -> None:
    """Create the schema in an empty database, migrate an older one, refuse a newer one."""
    found = con.execute("SELECT count(*) FROM information_schema.tables "
                        "WHERE table_schema = 'store' AND table_name = 'schema_info'").fetchall()
    if found[0][0] == 0:
        others = con.execute("SELECT count(*) FROM information_schema.tables").fetchall()[0][0]
        if others:
            raise FailedPrecondition(f"{path} is a DuckDB database but not a HeroDB one "
                                     "(no store.schema_info table); refusing to touch it")
        con.execute("BEGIN TRANSACTION")
        con.execute(_ddl())
        con.execute("COMMIT")
        return
    rows = con.execute("SELECT value FROM store.schema_info WHERE key = 'schema_version'"
                       ).fetchall()
    version = int(rows[0][0]) if rows else 0
    if version > SCHEMA_VERSION:
        raise FailedPrecondition(
            f"{path} has schema version {version}, newer than this HeroDB understands "
            f"({SCHEMA_VERSION}); upgrade HeroDB to open it")
    if version < SCHEMA_VERSION and read_only:
        raise FailedPrecondition(
            f"{path} has schema version {version}; open it once for writing to migrate it to "
            f"{SCHEMA_VERSION}")
    while version < SCHEMA_VERSION:
        if version not in MIGRATIONS:
            raise FailedPrecondition(
                f"{path} has schema version {version}; no migration to {SCHEMA_VERSION} exists, "
                "export it with the HeroDB that wrote it and import the bundle")
        con.execute("BEGIN TRANSACTION")
        con.execute(MIGRATIONS[version])
        version += 1
        con.execute("UPDATE store.schema_info SET value = ? WHERE key = 'schema_version'",
                    [str(version)])
        con.execute("COMMIT")
    if not read_only:
        ensure_version_rows(con)
        ensure_nodes_view(con)


def count_version_rows(current_only: bool) -> str:
    """SQL counting the rows each committed version (or each scene's current version) holds
    per layer table, from the validity ranges: (scene_id, version, table_name, rows)."""
    scope = ("JOIN store.scenes s ON s.scene_id = v.scene_id AND s.current_version = v.version"
             if current_only else "")
    return " UNION ALL ".join(
        f"SELECT v.scene_id, v.version, '{name}' AS table_name, count(r.scene_id) AS rows "
        f"FROM store.scene_versions v {scope} LEFT JOIN store.{name}_rows r ON "
        "r.scene_id = v.scene_id AND r.from_version <= v.version AND r.to_version > v.version "
        "WHERE v.status = 'committed' GROUP BY v.scene_id, v.version" for name in TABLES)


def has_vector_closes(con: duckdb.DuckDBPyConnection) -> bool:
    """Whether this store has `store.vector_closes` `(model_id, scene_id, layer, node_id,
    from_version, to_version)`: the deferred vector closes of a store written while updates
    kept them there (before they rode in their version rows), until a writable open folds
    them into LanceDB and drops the table."""
    return bool(con.execute("SELECT count(*) FROM information_schema.tables WHERE "
                            "table_schema = 'store' AND table_name = 'vector_closes'"
                            ).fetchall()[0][0])


def has_version_rows(con: duckdb.DuckDBPyConnection) -> bool:
    """Whether this store keeps per-version row counts (else they are counted per read)."""
    return bool(con.execute("SELECT count(*) FROM store.schema_info WHERE key = "
                            "'version_rows'").fetchall()[0][0])


def ensure_version_rows(con: duckdb.DuckDBPyConnection) -> None:
    """Give a store written before `store.version_rows` existed its counts, once."""
    if has_version_rows(con):
        return
    con.execute("BEGIN TRANSACTION")
    con.execute(_VERSION_ROWS_DDL)
    con.execute(f"INSERT INTO store.version_rows {count_version_rows(current_only=False)}")
    con.execute("INSERT INTO store.schema_info VALUES ('version_rows', '1')")
    con.execute("COMMIT")


def ensure_nodes_view(con: duckdb.DuckDBPyConnection) -> None:
    """Give a store written before the one-join `store.nodes` (`nodes_view` 2) that view, once
    (a view only: the rows it shows are the same; read-only opens keep the older one)."""
    if con.execute("SELECT count(*) FROM store.schema_info WHERE key = 'nodes_view' AND "
                   "value = '2'").fetchall()[0][0]:
        return
    con.execute("BEGIN TRANSACTION")
    con.execute(_nodes_view_ddl())
    con.execute("COMMIT")
