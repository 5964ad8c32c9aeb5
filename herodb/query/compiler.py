"""HQL syntax tree -> one DuckDB statement with named parameters.

Shape of the output: every MATCH/CALL/WITH segment up to a WITH becomes a CTE `w<k>`; the final
RETURN is the main SELECT. Nodes and edges are read from the store's physical tables
(`store.<layer>_rows`, filtered to the rows valid in the version), not its versioned views. Node
variables carry all their properties as columns from part to part; edges come from per-query
CTEs over `store.edges_rows`; variable-length relationships are
recursive CTEs; `similarity()` joins an Arrow table the executor registers (`_hql_sim<k>`)
after scoring the candidate nodes against the vector index; CALL procedures join their result
tables (`_hql_call<k>`). User values only ever travel as parameters ($p<n>); identifiers come
from `herodb.query.schema` or are generated."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from herodb.errors import QueryError
from herodb.query import ast
from herodb.query.parser import caret, suggest
from herodb.query.schema import LABELS, MAX_HOPS, PROCEDURES, RELS, USER_LABELS, Label, RelType

# (parent label, child label) -> the child's property holding its parent's id
PARENT_COLUMN = {("Building", "Floor"): "building_id", ("Floor", "Room"): "floor_id",
                 ("Room", "Object"): "room_id"}
AGGREGATES = {"count", "sum", "avg", "min", "max", "collect"}
_NUMERIC = {"int", "float"}
_SCALARS = {   # name -> (SQL function, argument type, result type); "same" keeps the type
    "abs": ("abs", "num", "same"), "sqrt": ("sqrt", "num", "float"),
    "round": ("round", "num", "same"), "floor": ("floor", "num", "same"),
    "ceil": ("ceil", "num", "same"), "exp": ("exp", "num", "float"),
    "log": ("ln", "num", "float"), "tolower": ("lower", "string", "string"),
    "lower": ("lower", "string", "string"), "toupper": ("upper", "string", "string"),
    "upper": ("upper", "string", "string"), "trim": ("trim", "string", "string"),
}
_OTHER_FUNCS = {"distance", "similarity", "id", "size", "length", "coalesce", "tostring",
                "tointeger", "tofloat", "point", "scene"}
FUNCTIONS = sorted(AGGREGATES | set(_SCALARS) | _OTHER_FUNCS)


# -- bindings -------------------------------------------------------------------------------
@dataclass
class NodeVar:
    label: Label
    cols: dict[str, str]                 # property -> SQL
    seed: str | None = None              # SELECT of a superset of its ids, to seed walks

    @property
    def id(self) -> str:
        return self.cols["id"]

    def position(self) -> str | None:
        p = self.label.position
        if p is None:
            return None
        if len(p) == 1:
            return f"CAST({self.cols[p[0]]} AS DOUBLE[])"
        return "[" + ", ".join(self.cols[c] for c in p) + "]"


@dataclass
class RelVar:
    rel: RelType
    cols: dict[str, tuple[str, str]]     # property -> (SQL, type)
    ident: str                           # SQL that is null exactly when it did not match


@dataclass
class Scalar:
    sql: str
    type: str


Binding = NodeVar | RelVar | Scalar


@dataclass
class T:
    """A compiled expression."""
    sql: str
    type: str                            # int float string bool list map null any node rel
    agg: bool = False
    sim: bool = False
    ref: Binding | None = None           # the node/relationship a bare variable names
    const: bool = False


@dataclass
class Ctx:
    """One SELECT being built: its FROM items, conditions and variables."""
    scope: dict[str, Binding]
    froms: list[str] = field(default_factory=list)
    where: list[tuple[str, bool]] = field(default_factory=list)   # (SQL, uses similarity)
    sim_joins: dict[tuple[str, str], str] = field(default_factory=dict)
    pending_sims: list["SimRequest"] = field(default_factory=list)
    allow_sim: bool = True
    # SQL of the row's scene id and version: the bound scene, or under USE SCENES * the
    # columns of the scene each row comes from
    scene: tuple[str, str] = ("$scene", "$version")

    def add_from(self, item: str) -> None:
        self.froms.append(item if not self.froms else "CROSS JOIN " + item)


@dataclass
class SimRequest:
    table: str                           # the Arrow table the executor registers
    node_id_sql: str
    query: str | list[float]             # a text, or a vector in the scene's space
    space: str | None
    candidates_sql: str = ""             # SELECT DISTINCT node_id ... (set when the part ends)


@dataclass
class CallRequest:
    table: str
    name: str
    args: list[Any]


@dataclass
class Compiled:
    sql: str
    params: dict[str, Any]
    columns: list[str]
    sims: list[SimRequest]
    calls: list[CallRequest]
    explain: bool
    # how user parameters reached the statement, so a cached compile can take new values:
    # `slots` maps a parameter to the bound names that carry its value (only its type shaped
    # the SQL); a `structural` one shaped the compile by its value (CALL and similarity()
    # arguments, hop and LIMIT counts)
    slots: dict[str, list[str]] = field(default_factory=dict)
    structural: frozenset[str] = frozenset()
    # the in-memory plan of the same query (herodb.query.memory), None where SQL answers it
    memory: Any = None


def compile_query(query: ast.Query, params: dict[str, Any], text: str) -> Compiled:
    return _Compiler(params, text).run(query)


class _Compiler:
    def __init__(self, params: dict[str, Any], text: str) -> None:
        self.user_params = params
        self.text = text
        self.params: dict[str, Any] = {}
        self.ctes: list[tuple[str, str, bool]] = []     # (name, body, inline)
        self.sims: list[SimRequest] = []
        self.calls: list[CallRequest] = []
        self.slots: dict[str, list[str]] = {}
        self.structural: set[str] = set()
        self.n = 0
        self.all_scenes = False          # USE SCENES *

    # -- helpers ----------------------------------------------------------------------------
    def err(self, message: str, pos: ast.Pos | None) -> QueryError:
        if pos is None or pos.line is None:
            return QueryError(message)
        return QueryError(message, line=pos.line, column=pos.column,
                          snippet=caret(self.text, pos.line, pos.column))

    def fresh(self, prefix: str) -> str:
        self.n += 1
        return f"{prefix}{self.n}"

    def bind(self, value: Any) -> str:
        name = f"p{len(self.params)}"
        self.params[name] = value
        return f"${name}"

    @staticmethod
    def rows_of(table: str) -> str:
        """A layer's physical table (`store.<layer>_rows`, each row with its validity range
        [from_version, to_version)); the `nodes` view has none. The executor only reads
        committed versions, so the versioned views' join with scene_versions adds nothing
        but time."""
        return "store.nodes" if table == "nodes" else f"store.{table}_rows"

    def scene_filter(self, ctx: Ctx, alias: str, table: str) -> str:
        """The rows of `alias` (over rows_of(table)) valid in the row's scene version."""
        sid, ver = ctx.scene
        if table == "nodes":
            return f"{alias}.scene_id = {sid} AND {alias}.version = {ver}"
        return (f"{alias}.scene_id = {sid} AND {alias}.from_version <= {ver} AND "
                f"{ver} < {alias}.to_version")

    def current(self, alias: str, table: str) -> tuple[str, str]:
        """(JOIN keeping the rows of `alias` valid in each scene's current version, SQL of that
        version)."""
        c = self.fresh("c")
        return (f"JOIN store.scenes AS {c} ON " +
                self.scene_filter(Ctx({}, scene=(f"{c}.scene_id", f"{c}.current_version")),
                                  alias, table), f"{c}.current_version")

    def cte(self, name: str, body: str, inline: bool = False) -> str:
        """Add a CTE; `inline` ones are NOT MATERIALIZED so filters push into them."""
        if name not in {n for n, _, _ in self.ctes}:
            self.ctes.append((name, body, inline))
        return name

    def with_clause(self) -> str:
        if not self.ctes:
            return ""
        recursive = any(n.startswith("_walk") for n, _, _ in self.ctes)
        return (("WITH RECURSIVE " if recursive else "WITH ") + ",\n".join(
            f"{n} AS {'NOT MATERIALIZED ' if inline else ''}({b})" for n, b, inline in self.ctes)
            + "\n")

    # -- the query --------------------------------------------------------------------------
    def run(self, q: ast.Query) -> Compiled:
        self.params.update(scene=None, version=None)     # filled in by the executor
        clauses = list(q.clauses)
        last = clauses[-1]
        for c in clauses[:-1]:
            if isinstance(c, ast.Projection) and c.final:
                raise self.err("RETURN ends a query; use WITH to chain parts", c.pos)
        if isinstance(last, ast.Call):
            names = [a for _, a in last.yields] if last.yields is not None else \
                list(PROCEDURES.get(last.name, ((), {}))[1])
            clauses.append(ast.Projection([ast.Item(ast.Var(n), n) for n in names]))
        elif not (isinstance(last, ast.Projection) and last.final):
            lines = self.text.rstrip().splitlines() or [""]
            raise self.err("a query ends with RETURN (or with a CALL)",
                           ast.Pos(len(lines), len(lines[-1]) + 1))
        ctx = Ctx({})
        if q.all_scenes:
            self.all_scenes = True
            ctx.add_from(self.cte("_scenes", "SELECT scene_id, current_version AS version "
                                             "FROM store.scenes") + " AS _s0")
            ctx.scene = ("_s0.scene_id", "_s0.version")
        for c in clauses:
            if isinstance(c, ast.Match):
                self.match(ctx, c)
            elif isinstance(c, ast.Call):
                self.call(ctx, c)
            elif c.final:
                sql, columns = self.projection(ctx, c)
            else:
                ctx = self.with_(ctx, c)
        return Compiled(self.with_clause() + sql, self.params, columns, self.sims, self.calls,
                        q.explain, self.slots, frozenset(self.structural))

    def finish_part(self, ctx: Ctx) -> tuple[str, str]:
        """FROM ... WHERE ... of the part, and settle its similarity candidates."""
        base = ("FROM " + " ".join(ctx.froms)) if ctx.froms else ""
        plain = [w for w, s in ctx.where if not s]
        ctes = self.with_clause()
        for req in ctx.pending_sims:
            req.candidates_sql = (f"{ctes}SELECT DISTINCT {req.node_id_sql} AS node_id {base}"
                                  + (" WHERE " + " AND ".join(plain) if plain else ""))
        ctx.pending_sims = []
        joins = " ".join(f"LEFT JOIN {t} AS {t} ON {t}.node_id = {idsql}"
                         for (idsql, _), t in ctx.sim_joins.items())
        where = " AND ".join(f"({w})" for w, _ in ctx.where)
        return f"{base} {joins}".strip(), (f"WHERE {where}" if where else "")

    # -- MATCH ------------------------------------------------------------------------------
    def match(self, ctx: Ctx, m: ast.Match) -> None:
        if not m.optional:
            self.patterns(ctx, m.patterns)
            if m.where is not None:
                self.where(ctx, m.where)
            return
        sub = Ctx(dict(ctx.scope), allow_sim=False, scene=ctx.scene)
        self.patterns(sub, m.patterns)
        if m.where is not None:
            self.where(sub, m.where)
        alias = self.fresh("o")
        cols, rebound = [], {}
        for name, b in sub.scope.items():
            if name in ctx.scope and ctx.scope[name] is b:
                continue
            if isinstance(b, NodeVar):
                new = {}
                for prop, sql in b.cols.items():
                    col = f"{name_col(len(cols))}_{prop}"
                    cols.append(f"{sql} AS {col}")
                    new[prop] = f"{alias}.{col}"
                rebound[name] = NodeVar(b.label, new)
            elif isinstance(b, RelVar):
                new_r, ident = {}, f"{name_col(len(cols))}_ident"
                cols.append(f"{b.ident} AS {ident}")
                for prop, (sql, typ) in b.cols.items():
                    col = f"{name_col(len(cols))}_{prop}"
                    cols.append(f"{sql} AS {col}")
                    new_r[prop] = (f"{alias}.{col}", typ)
                rebound[name] = RelVar(b.rel, new_r, f"{alias}.{ident}")
        base = ("FROM " + " ".join(sub.froms)) if sub.froms else ""
        where = " AND ".join(f"({w})" for w, _ in sub.where)
        select = ", ".join(cols) or "1 AS hit"
        body = f"SELECT {select} {base}" + (f" WHERE {where}" if where else "")
        ctx.froms.append(f"LEFT JOIN LATERAL ({body}) AS {alias} ON TRUE" if ctx.froms else
                         f"(SELECT 1) AS {alias}_seed LEFT JOIN LATERAL ({body}) AS {alias} "
                         "ON TRUE")
        ctx.scope.update(rebound)

    def where(self, ctx: Ctx, e: ast.Expr) -> None:
        for part in _conjuncts(e):
            t = self.expr(ctx, part)
            if t.agg:
                raise self.err("aggregates belong in RETURN or WITH, not in WHERE", part.pos)
            self.expect(t, {"bool"}, part, "a WHERE condition must be true or false")
            ctx.where.append((t.sql, t.sim))

    def patterns(self, ctx: Ctx, patterns: list[ast.Pattern]) -> None:
        edges: list[tuple[str, str, str]] = []      # (edge kind, end a, end b) of single hops
        for p in patterns:
            labels = self.infer_labels(ctx, p)
            nodes = [self.node(ctx, n, labels[i]) for i, n in enumerate(p.nodes)]
            for i, r in enumerate(p.rels):
                self.rel(ctx, r, RELS[r.type], nodes[i], nodes[i + 1], edges)
        for i, (k1, a1, b1) in enumerate(edges):     # one edge is used once per MATCH
            for k2, a2, b2 in edges[i + 1:]:
                if k1 == k2:
                    ctx.where.append((f"NOT (({a1} = {a2} AND {b1} = {b2}) OR "
                                      f"({a1} = {b2} AND {b1} = {a2}))", False))

    def infer_labels(self, ctx: Ctx, p: ast.Pattern) -> list[str]:
        labels: list[str | None] = []
        for n in p.nodes:
            bound = ctx.scope.get(n.var) if n.var else None
            if bound is not None and not isinstance(bound, NodeVar):
                raise self.err(f"{n.var} is not a node here", n.pos)
            if n.label is not None and n.label not in USER_LABELS:
                raise self.err(f"unknown label {n.label!r}" + suggest(n.label, USER_LABELS),
                               n.pos)
            if bound is not None and n.label is not None and bound.label.name not in (
                    n.label, "Node"):
                raise self.err(f"{n.var} is a {bound.label.name}, not a {n.label}", n.pos)
            labels.append(n.label or (bound.label.name if bound is not None else None))
        for r in p.rels:
            if r.type is None:
                raise self.err("give the relationship a type: " + ", ".join(RELS), r.pos)
            if r.type not in RELS:
                raise self.err(f"unknown relationship type {r.type!r}" +
                               suggest(r.type, list(RELS)), r.pos)
        changed = True
        while changed:
            changed = False
            for i, r in enumerate(p.rels):
                for side, label in self.rel_ends(r, labels[i], labels[i + 1]).items():
                    if labels[i + side] is None and label is not None:
                        labels[i + side] = label
                        changed = True
        return [lab or "Node" for lab in labels]

    def rel_ends(self, r: ast.RelPattern, left: str | None, right: str | None
                 ) -> dict[int, str | None]:
        """Labels the two ends must have (0: left, 1: right) where the type decides them."""
        rel = RELS[r.type]
        ends = list(rel.ends)
        if r.variable and rel.name in ("CONTAINS", "IN"):
            order = ["Building", "Floor", "Room", "Object"]
            if rel.inverse:
                order.reverse()
            ends = [(a, b) for i, a in enumerate(order) for b in order[i + (r.min_hops != 0):]]
        oriented = {"->": ends, "<-": [(b, a) for a, b in ends]}.get(
            r.direction, ends + [(b, a) for a, b in ends])
        fits = [(a, b) for a, b in oriented if left in (None, "Node", a) and
                right in (None, "Node", b)]
        if not fits:
            shown = ", ".join(f"{a}->{b}" for a, b in rel.ends)
            arrow = {"->": ("-", "->"), "<-": ("<-", "-")}.get(r.direction, ("-", "-"))
            raise self.err(f"({left or ''}){arrow[0]}[:{rel.name}]{arrow[1]}({right or ''}) "
                           "never matches: "
                           f"{rel.name} joins {shown}", r.pos)
        if rel.name == "PASSES" and r.direction == "-" and left is None and right is None:
            fits = fits[:1]
        return {0: fits[0][0] if len({a for a, _ in fits}) == 1 else None,
                1: fits[0][1] if len({b for _, b in fits}) == 1 else None}

    def node(self, ctx: Ctx, n: ast.NodePattern, label_name: str) -> NodeVar:
        bound = ctx.scope.get(n.var) if n.var else None
        fresh = not isinstance(bound, NodeVar)
        if fresh:
            label = LABELS[label_name]
            alias = self.fresh("n")
            ctx.add_from(f"{self.rows_of(label.table)} AS {alias}")
            ctx.where.append((self.scene_filter(ctx, alias, label.table), False))
            var = NodeVar(label, {p: f"{alias}.{c}" for p, (c, _) in label.props.items()})
            if n.var:
                ctx.scope[n.var] = var
        else:
            var = bound
        values = {}
        for prop, e in n.props.items():
            if prop not in var.label.props:
                raise self.err(f"{var.label.name} has no property {prop!r}" +
                               suggest(prop, list(var.label.props)), n.pos)
            values[prop] = self.equal(ctx, var.cols[prop], var.label.props[prop][1], e, prop)
        if fresh and values and all(t.const for t in values.values()):
            a = self.fresh("s")
            # a superset of the ids; under USE SCENES * of every scene and version
            conds = ([] if self.all_scenes else
                     [self.scene_filter(Ctx({}), a, var.label.table)]) + \
                [f"{a}.{var.label.props[p][0]} = {t.sql}" for p, t in values.items()]
            var.seed = (f"SELECT {a}.{var.label.props['id'][0]} FROM "
                        f"{self.rows_of(var.label.table)} "
                        f"AS {a} WHERE {' AND '.join(conds)}")
        return var

    def equal(self, ctx: Ctx, sql: str, typ: str, e: ast.Expr, prop: str) -> T:
        t = self.expr(ctx, e)
        if t.agg or t.sim:
            raise self.err("a property map takes plain values", e.pos)
        self.comparable(T(sql, typ), t, e, f"property {prop}")
        ctx.where.append((f"{sql} = {t.sql}", False))
        return t

    def rel(self, ctx: Ctx, r: ast.RelPattern, rel: RelType, left: NodeVar, right: NodeVar,
            edges: list) -> None:
        tail, head = (right, left) if r.direction == "<-" else (left, right)
        if rel.name == "PASSES":
            if r.variable:
                raise self.err("PASSES is one hop; it cannot be variable-length", r.pos)
            if tail.label.name != "NavNode":
                tail, head = head, tail
            if tail.label.name != "NavNode":     # an end bound before as an unlabelled node
                raise self.err("PASSES joins a NavNode to an Object; neither end is bound as "
                               "a NavNode here (label the variable where it is first matched)",
                               r.pos)
            ctx.where.append((f"{tail.cols['object_id']} = {head.id}", False))
            binding = RelVar(rel, {}, tail.id)
        elif r.variable:
            binding = self.var_length(ctx, r, rel, tail, head)
        elif self.parent_link(ctx, rel, r, tail, head, edges):
            binding = RelVar(rel, {}, edges[-1][2])
        else:
            cte = self.edge_cte(rel, undirected=rel.undirected or r.direction == "-")
            alias = self.fresh("e")
            ctx.add_from(f"{cte} AS {alias}")
            a, b = (head, tail) if rel.inverse else (tail, head)
            ctx.where.append((f"{alias}.a = {a.id} AND {alias}.b = {b.id}", False))
            if self.all_scenes:
                ctx.where.append((f"{alias}.sid = {ctx.scene[0]} AND "
                                  f"{alias}.ver = {ctx.scene[1]}", False))
            edges.append((rel.edge_kinds[0], f"{alias}.a", f"{alias}.b"))
            binding = RelVar(rel, {p: (f"{alias}.{c}", t) for p, (c, t) in rel.props.items()},
                             f"{alias}.a")
        for prop, e in r.props.items():
            if prop not in binding.cols:
                raise self.err(f"{rel.name} has no property {prop!r}" +
                               suggest(prop, list(binding.cols)), r.pos)
            sql, typ = binding.cols[prop]
            self.equal(ctx, sql, typ, e, prop)
        if r.var:
            if r.var in ctx.scope:
                raise self.err(f"variable {r.var} is already bound", r.pos)
            ctx.scope[r.var] = binding

    def parent_link(self, ctx: Ctx, rel: RelType, r: ast.RelPattern, tail: NodeVar,
                    head: NodeVar, edges: list) -> bool:
        """A hierarchy hop between two known layers joins on the child's parent id, the
        column the `contains` edges are derived from (what a person would write)."""
        if rel.name not in ("CONTAINS", "IN"):
            return False
        parent, child = (head, tail) if rel.inverse else (tail, head)
        if r.direction == "-" and (child.label.name, parent.label.name) in PARENT_COLUMN:
            parent, child = child, parent
        fk = PARENT_COLUMN.get((parent.label.name, child.label.name))
        if fk is None:
            return False
        ctx.where.append((f"{child.cols[fk]} = {parent.id}", False))
        edges.append(("contains", parent.id, child.id))
        return True

    def edge_cte(self, rel: RelType, undirected: bool) -> str:
        kinds = ", ".join(f"'{k}'" for k in rel.edge_kinds)     # schema constants
        if self.all_scenes:   # every scene's current edges, with their scene (sid, ver)
            join, ver = self.current("x", "edges")
            src = f"FROM store.edges_rows AS x {join} WHERE x.kind IN ({kinds})"
            cols = f"kind, length, cost, via_object, x.scene_id AS sid, {ver} AS ver"
        else:
            src = (f"FROM store.edges_rows AS x WHERE {self.scene_filter(Ctx({}), 'x', 'edges')}"
                   f" AND kind IN ({kinds})")
            cols = "kind, length, cost, via_object"
        body = f"SELECT src AS a, dst AS b, {cols} {src}"
        if undirected:
            body += f" UNION ALL SELECT dst, src, {cols} {src}"
        name = f"_e_{rel.edge_kinds[0]}{'_u' if undirected else ''}"
        return self.cte(name, body, inline=True)

    def var_length(self, ctx: Ctx, r: ast.RelPattern, rel: RelType, tail: NodeVar,
                   head: NodeVar) -> RelVar:
        lo = r.min_hops if r.min_hops is not None else 1
        hi = r.max_hops if r.max_hops is not None else MAX_HOPS
        if not 0 <= lo <= hi <= MAX_HOPS:
            raise self.err(f"hops must satisfy 0 <= min <= max <= {MAX_HOPS}; got {lo}..{hi}",
                           r.pos)
        undirected = rel.undirected or r.direction == "-"
        pairs = self.edge_cte(rel, undirected=undirected)
        f, t = ("b", "a") if rel.inverse else ("a", "b")
        if tail.seed is None and head.seed is not None:     # walk from the known end
            tail, head = head, tail
            if not undirected:
                f, t = t, f
        walk, reach = self.fresh("_walk"), self.fresh("_reach")
        hi_p, lo_p = self.bind(hi), self.bind(lo)
        seeded = f" WHERE {f} IN ({tail.seed})" if tail.seed else ""
        # under USE SCENES * a walk stays in its scene: (sid, ver) go along
        sc, wsc = ("sid, ver, ", "w.sid, w.ver, ") if self.all_scenes else ("", "")
        same = " AND p.sid = w.sid AND p.ver = w.ver" if self.all_scenes else ""
        self.cte(walk, f"SELECT {sc}{f} AS s, {t} AS n, 1 AS d FROM {pairs}{seeded} UNION "
                       f"SELECT {wsc}w.s, p.{t}, w.d + 1 FROM {walk} w JOIN {pairs} p ON "
                       f"p.{f} = w.n{same} WHERE w.d < {hi_p}")
        # the walk starts at one hop, so *0..0 needs the bound here too
        body = (f"SELECT {sc}s, n, min(d) AS hops FROM {walk} WHERE s <> n AND d <= {hi_p} "
                f"GROUP BY {sc}s, n")
        if lo == 0:
            lab, idc = tail.label, tail.label.props["id"][0]
            if self.all_scenes:
                join, ver = self.current("z", lab.table)
                body += (f" UNION ALL SELECT z.scene_id, {ver}, z.{idc}, z.{idc}, 0 FROM "
                         f"{self.rows_of(lab.table)} AS z {join}")
            else:
                ids = tail.seed or (f"SELECT z.{idc} FROM {self.rows_of(lab.table)} AS z WHERE "
                                    + self.scene_filter(Ctx({}), "z", lab.table))
                body += f" UNION ALL SELECT id, id, 0 FROM ({ids}) AS z(id)"
        self.cte(reach, body)
        alias = self.fresh("v")
        ctx.add_from(f"{reach} AS {alias}")
        ctx.where.append((f"{alias}.s = {tail.id} AND {alias}.n = {head.id} AND "
                          f"{alias}.hops >= {lo_p}", False))
        if self.all_scenes:
            ctx.where.append((f"{alias}.sid = {ctx.scene[0]} AND {alias}.ver = {ctx.scene[1]}",
                              False))
        return RelVar(rel, {"hops": (f"{alias}.hops", "int")}, f"{alias}.hops")

    # -- CALL -------------------------------------------------------------------------------
    def call(self, ctx: Ctx, c: ast.Call) -> None:
        if c.name.lower() not in PROCEDURES:
            raise self.err(f"unknown procedure {c.name!r}" + suggest(c.name, list(PROCEDURES)),
                           c.pos)
        name = c.name.lower()
        if self.all_scenes:
            raise self.err(f"CALL {name}() reads one scene; it does not go with USE SCENES *",
                           c.pos)
        arg_names, columns = PROCEDURES[name]
        required = len(arg_names) - 1                    # the options map is optional
        if not required <= len(c.args) <= len(arg_names):
            raise self.err(f"{name}() takes {', '.join(arg_names)} (the last is optional); "
                           f"got {len(c.args)} argument(s)", c.pos)
        args = [self.constant(a) for a in c.args]
        table = f"_hql_call{len(self.calls)}"
        self.calls.append(CallRequest(table, name, args))
        ctx.add_from(f"{table} AS {table}")
        yields = c.yields if c.yields is not None else [(k, k) for k in columns]
        for col, alias in yields:
            if col not in columns:
                raise self.err(f"{name}() yields no column {col!r}" +
                               suggest(col, list(columns)), c.pos)
            if alias in ctx.scope:
                raise self.err(f"variable {alias} is already bound; YIELD {col} AS another",
                               c.pos)
            ctx.scope[alias] = Scalar(f"{table}.{col}", columns[col])
        if c.where is not None:
            self.where(ctx, c.where)

    def constant(self, e: ast.Expr) -> Any:
        if isinstance(e, ast.Literal):
            return e.value
        if isinstance(e, ast.Param):
            self.structural.add(e.name)
            return self.param_value(e)
        if isinstance(e, ast.ListExpr):
            return [self.constant(i) for i in e.items]
        if isinstance(e, ast.MapExpr):
            return {k: self.constant(v) for k, v in e.items.items()}
        if isinstance(e, ast.Unary) and e.op == "-":
            v = self.constant(e.operand)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return -v
        raise self.err("procedure arguments and hop bounds are literals or $parameters", e.pos)

    def param_value(self, e: ast.Param) -> Any:
        if e.name not in self.user_params:
            given = ", ".join(f"${k}" for k in sorted(self.user_params)) or "none"
            raise self.err(f"parameter ${e.name} has no value (given: {given})", e.pos)
        return self.user_params[e.name]

    # -- WITH / RETURN ----------------------------------------------------------------------
    def with_(self, ctx: Ctx, p: ast.Projection) -> Ctx:
        name = self.fresh("w")
        cols, scope, items = [], {}, []
        for i, item in enumerate(p.items):
            alias = item.alias
            if alias is None:
                if not isinstance(item.expr, ast.Var):
                    raise self.err(f"name this WITH item: {item.expr.pos.text} AS name",
                                   item.expr.pos)
                alias = item.expr.name
            if alias in scope:
                raise self.err(f"{alias} is projected twice", item.expr.pos)
            t = self.expr(ctx, item.expr)
            items.append((alias, t))
            if isinstance(t.ref, NodeVar):
                new = {}
                for prop, sql in t.ref.cols.items():
                    col = f"{name_col(i)}_{prop}"
                    cols.append((f"{sql}", col))
                    new[prop] = f"{name}.{col}"
                scope[alias] = NodeVar(t.ref.label, new,
                                       seed=f"SELECT DISTINCT {new['id']} FROM {name}")
            elif isinstance(t.ref, RelVar):
                new_r = {}
                cols.append((t.ref.ident, f"{name_col(i)}_ident"))
                for prop, (sql, typ) in t.ref.cols.items():
                    col = f"{name_col(i)}_{prop}"
                    cols.append((sql, col))
                    new_r[prop] = (f"{name}.{col}", typ)
                scope[alias] = RelVar(t.ref.rel, new_r, f"{name}.{name_col(i)}_ident")
            else:
                col = name_col(i)
                cols.append((t.sql, col))
                scope[alias] = Scalar(f"{name}.{col}", t.type)
        if self.all_scenes:          # each row keeps its scene into the next part
            cols += [(ctx.scene[0], "_sid"), (ctx.scene[1], "_ver")]
        body = self.select(ctx, p, items, cols)
        self.cte(name, body)
        nxt = Ctx(scope, scene=(f"{name}._sid", f"{name}._ver") if self.all_scenes else
                  ctx.scene)
        nxt.add_from(f"{name} AS {name}")
        if p.where is not None:
            self.where(nxt, p.where)
        return nxt

    def projection(self, ctx: Ctx, p: ast.Projection) -> tuple[str, list[str]]:
        names, cols, items = [], [], []
        for i, item in enumerate(p.items):
            out = item.alias or " ".join(item.expr.pos.text.split()) or f"column{i}"
            if out in names:
                raise self.err(f"two columns are named {out!r}; rename one with AS",
                               item.expr.pos)
            t = self.expr(ctx, item.expr)
            names.append(out)
            items.append((out, t))
            cols.append((self.value(t), name_col(i)))
        return self.select(ctx, p, items, cols), names

    def value(self, t: T) -> str:
        """A node or relationship as a struct of its properties, anything else as is."""
        if isinstance(t.ref, NodeVar):
            fields = ", ".join(f"{k} := {v}" for k, v in t.ref.cols.items())
            return f"CASE WHEN {t.ref.id} IS NULL THEN NULL ELSE struct_pack({fields}) END"
        if isinstance(t.ref, RelVar):
            fields = ", ".join(f"{k} := {v}" for k, (v, _) in t.ref.cols.items())
            typ = self.bind(t.ref.rel.name)
            return (f"CASE WHEN {t.ref.ident} IS NULL THEN NULL ELSE "
                    f"struct_pack(type := {typ}{', ' + fields if fields else ''}) END")
        return t.sql

    def select(self, ctx: Ctx, p: ast.Projection, items: list[tuple[str, T]],
               cols: list[tuple[str, str]]) -> str:
        agg = any(t.agg for _, t in items)
        sort_scope = dict(ctx.scope)
        for alias, t in items:
            sort_scope[alias] = t.ref if t.ref is not None else Scalar(t.sql, t.type)
        order, hidden = [], []
        texts = {" ".join(it.expr.pos.text.split()): i for i, it in enumerate(p.items)}
        aliases = {alias: i for i, (alias, _) in enumerate(items)}
        for s in p.order:
            key = " ".join(s.expr.pos.text.split())
            if isinstance(s.expr, ast.Var) and s.expr.name in aliases:
                ref = name_col(aliases[s.expr.name])
            elif key in texts:
                ref = name_col(texts[key])
            else:
                t = self.expr(Ctx(sort_scope, sim_joins=ctx.sim_joins,
                                  pending_sims=ctx.pending_sims, scene=ctx.scene), s.expr)
                if p.distinct or (agg and not t.agg and not t.const):
                    raise self.err("with DISTINCT or aggregates, ORDER BY uses the projected "
                                   "columns", s.expr.pos)
                ref = f"s{len(hidden)}"
                hidden.append((self.value(t), ref))
            order.append(f"{ref} {'DESC' if s.descending else 'ASC'} NULLS LAST"
                         if not s.descending else f"{ref} DESC NULLS FIRST")
        from_, where = self.finish_part(ctx)
        select = ", ".join(f"{sql} AS {col}" for sql, col in cols + hidden)
        inner = (f"SELECT {'DISTINCT ' if p.distinct else ''}{select} {from_} {where}"
                 f"{' GROUP BY ALL' if agg else ''}").strip()
        tail = ""
        if order:
            tail += " ORDER BY " + ", ".join(order)
        if p.limit is not None:
            tail += f" LIMIT {self.count_arg(p.limit, 'LIMIT')}"
        if p.skip is not None:
            tail += f" OFFSET {self.count_arg(p.skip, 'SKIP')}"
        if not hidden:
            return inner + tail
        visible = ", ".join(col for _, col in cols)
        return f"SELECT {visible} FROM ({inner}) AS q{tail}"

    def count_arg(self, e: ast.Expr, what: str) -> str:
        v = self.constant(e)
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise self.err(f"{what} takes a non-negative integer, got {v!r}", e.pos)
        return self.bind(v)

    # -- expressions ------------------------------------------------------------------------
    def expect(self, t: T, types: set[str], e: ast.Expr, why: str,
               whole: ast.Expr | None = None) -> None:
        if t.type in types | {"null", "any"}:
            return
        if whole is None or whole is e:
            raise self.err(f"type error in `{e.pos.text}`: {why}; it is {_kind(t.type)}",
                           e.pos)
        raise self.err(f"type error in `{whole.pos.text}`: {why}; `{e.pos.text}` is "
                       f"{_kind(t.type)}", whole.pos)

    def comparable(self, a: T, b: T, e: ast.Expr, what: str) -> None:
        ok = {a.type, b.type} & {"null", "any"} or a.type == b.type or \
            {a.type, b.type} <= _NUMERIC
        if not ok:
            raise self.err(f"type error in `{e.pos.text}`: cannot compare {_kind(a.type)} "
                           f"with {_kind(b.type)} ({what})", e.pos)

    def expr(self, ctx: Ctx, e: ast.Expr) -> T:
        method = getattr(self, "x_" + type(e).__name__.lower())
        return method(ctx, e)

    def x_literal(self, ctx: Ctx, e: ast.Literal) -> T:
        v = e.value
        if v is None:
            return T("NULL", "null", const=True)
        if isinstance(v, bool):
            return T("TRUE" if v else "FALSE", "bool", const=True)
        return T(self.bind(v), type_of(v), const=True)

    def x_param(self, ctx: Ctx, e: ast.Param) -> T:
        v = self.param_value(e)
        typ = type_of(v)
        if typ == "map":
            raise self.err(f"${e.name} is a map; maps only go to CALL procedures", e.pos)
        if typ == "unsupported":
            raise self.err(f"${e.name} has an unsupported type {type(v).__name__}", e.pos)
        if v is None:
            return T("NULL", "null", const=True)
        bound = self.bind(v)
        self.slots.setdefault(e.name, []).append(bound[1:])
        return T(bound, typ, const=True)

    def x_var(self, ctx: Ctx, e: ast.Var) -> T:
        b = ctx.scope.get(e.name)
        if b is None:
            near = suggest(e.name, sorted(ctx.scope)) if ctx.scope else " (nothing is bound)"
            raise self.err(f"unknown variable {e.name!r}{near}", e.pos)
        if isinstance(b, NodeVar):
            return T(b.id, "node", ref=b)
        if isinstance(b, RelVar):
            return T(b.ident, "rel", ref=b)
        return T(b.sql, b.type)

    def x_prop(self, ctx: Ctx, e: ast.Prop) -> T:
        s = self.expr(ctx, e.subject)
        if isinstance(s.ref, NodeVar):
            lab = s.ref.label
            if e.name not in lab.props:
                raise self.err(f"{lab.name} has no property {e.name!r}" +
                               suggest(e.name, list(lab.props)), e.pos)
            return T(s.ref.cols[e.name], lab.props[e.name][1])
        if isinstance(s.ref, RelVar):
            if e.name not in s.ref.cols:
                have = list(s.ref.cols)
                raise self.err(f"{s.ref.rel.name} relationships have no property {e.name!r}"
                               + (suggest(e.name, have) if have else " (they have none)"),
                               e.pos)
            sql, typ = s.ref.cols[e.name]
            return T(sql, typ)
        raise self.err(f"type error in `{e.pos.text}`: properties belong to nodes and "
                       f"relationships; {e.subject.pos.text} is {_kind(s.type)}", e.pos)

    def x_index(self, ctx: Ctx, e: ast.Index) -> T:
        s, i = self.expr(ctx, e.subject), self.expr(ctx, e.index)
        self.expect(s, {"list"}, e.subject, "only lists can be indexed")
        self.expect(i, {"int"}, e.index, "a list index is an integer")
        return T(f"({s.sql})[CASE WHEN {i.sql} >= 0 THEN {i.sql} + 1 ELSE {i.sql} END]", "any",
                 s.agg or i.agg, s.sim or i.sim)

    def x_listexpr(self, ctx: Ctx, e: ast.ListExpr) -> T:
        items = [self.expr(ctx, i) for i in e.items]
        kinds = {("num" if t.type in _NUMERIC else t.type) for t in items} - {"null"}
        if len(kinds) > 1:
            raise self.err(f"type error in `{e.pos.text}`: a list holds one kind of value, "
                           f"this one mixes {', '.join(sorted(kinds))}", e.pos)
        if any(t.type in ("node", "rel") for t in items):
            raise self.err("lists of nodes are not supported; use their ids", e.pos)
        return T("[" + ", ".join(t.sql for t in items) + "]", "list",
                 any(t.agg for t in items), any(t.sim for t in items),
                 const=all(t.const for t in items))

    def x_mapexpr(self, ctx: Ctx, e: ast.MapExpr) -> T:
        raise self.err("maps are only procedure options (CALL path(a, b, {...}))", e.pos)

    def x_unary(self, ctx: Ctx, e: ast.Unary) -> T:
        t = self.expr(ctx, e.operand)
        if e.op == "NOT":
            self.expect(t, {"bool"}, e.operand, "NOT needs true or false")
            return T(f"(NOT {t.sql})", "bool", t.agg, t.sim, const=t.const)
        self.expect(t, _NUMERIC, e.operand, "minus needs a number")
        return T(f"(-{t.sql})", t.type, t.agg, t.sim, const=t.const)

    def x_binary(self, ctx: Ctx, e: ast.Binary) -> T:
        a, b = self.expr(ctx, e.left), self.expr(ctx, e.right)
        flags = dict(agg=a.agg or b.agg, sim=a.sim or b.sim, const=a.const and b.const)
        op = e.op
        if op in ("AND", "OR"):
            self.expect(a, {"bool"}, e.left, f"{op} needs true or false", e)
            self.expect(b, {"bool"}, e.right, f"{op} needs true or false", e)
            return T(f"({a.sql} {op} {b.sql})", "bool", **flags)
        if op in ("=", "<>", "<", "<=", ">", ">="):
            if "node" in (a.type, b.type) or "rel" in (a.type, b.type):
                if a.type != b.type or op not in ("=", "<>") or "rel" in (a.type,):
                    raise self.err(f"type error in `{e.pos.text}`: nodes compare with = or <> "
                                   "to nodes only", e.pos)
            else:
                self.comparable(a, b, e, op)
            return T(f"({a.sql} {op} {b.sql})", "bool", **flags)
        if op == "IN":
            self.expect(b, {"list"}, e.right, "IN needs a list on its right", e)
            return T(f"list_contains({b.sql}, {a.sql})", "bool", **flags)
        if op in ("STARTS WITH", "ENDS WITH", "CONTAINS"):
            self.expect(a, {"string"}, e.left, f"{op} works on strings", e)
            self.expect(b, {"string"}, e.right, f"{op} works on strings", e)
            fn = {"STARTS WITH": "starts_with", "ENDS WITH": "ends_with",
                  "CONTAINS": "contains"}[op]
            return T(f"{fn}({a.sql}, {b.sql})", "bool", **flags)
        if op == "+" and a.type in ("string", "list") and a.type == b.type:
            fn = "concat" if a.type == "string" else "list_concat"
            return T(f"{fn}({a.sql}, {b.sql})", a.type, **flags)
        self.expect(a, _NUMERIC, e.left, f"{op} needs numbers", e)
        self.expect(b, _NUMERIC, e.right, f"{op} needs numbers", e)
        typ = "float" if op == "/" or "float" in (a.type, b.type) else \
            "int" if {a.type, b.type} <= {"int"} else "any"
        if op == "%":
            return T(f"({a.sql} % {b.sql})", typ, **flags)
        return T(f"({a.sql} {op} {b.sql})", typ, **flags)

    def x_isnull(self, ctx: Ctx, e: ast.IsNull) -> T:
        t = self.expr(ctx, e.operand)
        return T(f"({t.sql} IS {'NOT ' if e.negated else ''}NULL)", "bool", t.agg, t.sim)

    def x_case(self, ctx: Ctx, e: ast.Case) -> T:
        parts, types, flags = [], set(), []
        for cond, val in e.whens:
            c, v = self.expr(ctx, cond), self.expr(ctx, val)
            self.expect(c, {"bool"}, cond, "WHEN needs true or false")
            parts.append(f"WHEN {c.sql} THEN {v.sql}")
            types.add(v.type)
            flags += [c, v]
        if e.default is not None:
            d = self.expr(ctx, e.default)
            parts.append(f"ELSE {d.sql}")
            types.add(d.type)
            flags.append(d)
        types -= {"null"}
        typ = types.pop() if len(types) == 1 else "float" if types <= _NUMERIC else "any"
        return T(f"(CASE {' '.join(parts)} END)", typ, any(t.agg for t in flags),
                 any(t.sim for t in flags))

    def x_func(self, ctx: Ctx, e: ast.Func) -> T:
        name = e.name
        if name in AGGREGATES:
            return self.aggregate(ctx, e)
        if e.distinct:
            raise self.err(f"DISTINCT only goes inside aggregates, not {name}()", e.pos)
        if name == "similarity":
            return self.similarity(ctx, e)
        args = [self.expr(ctx, a) for a in e.args]
        flags = dict(agg=any(a.agg for a in args), sim=any(a.sim for a in args))
        if name in _SCALARS:
            fn, arg, res = _SCALARS[name]
            self.arity(e, 1)
            self.expect(args[0], _NUMERIC if arg == "num" else {arg}, e.args[0],
                        f"{name}() takes {'a number' if arg == 'num' else 'a string'}")
            return T(f"{fn}({args[0].sql})", args[0].type if res == "same" else res, **flags)
        if name == "distance":
            self.arity(e, 2)
            pts = [self.point(a, x) for a, x in zip(args, e.args)]
            return T(f"list_distance({pts[0]}, {pts[1]})", "float", **flags)
        if name == "scene":
            self.arity(e, 0)
            return T(f"(SELECT name FROM store.scenes WHERE scene_id = {ctx.scene[0]})",
                     "string")
        if name == "id":
            self.arity(e, 1)
            if not isinstance(args[0].ref, NodeVar):
                raise self.err(f"type error in `{e.pos.text}`: id() takes a node", e.pos)
            return T(args[0].ref.id, "int", **flags)
        if name in ("size", "length"):
            self.arity(e, 1)
            self.expect(args[0], {"string", "list"}, e.args[0], f"{name}() takes a string or "
                        "a list")
            fn = "length" if args[0].type == "string" else "len"
            return T(f"{fn}({args[0].sql})", "int", **flags)
        if name == "coalesce":
            if not args:
                raise self.err("coalesce() takes at least one argument", e.pos)
            types = {a.type for a in args} - {"null"}
            return T(f"coalesce({', '.join(a.sql for a in args)})",
                     types.pop() if len(types) == 1 else "any", **flags)
        if name in ("tostring", "tointeger", "tofloat"):
            self.arity(e, 1)
            sqlt, typ = {"tostring": ("VARCHAR", "string"), "tointeger": ("BIGINT", "int"),
                         "tofloat": ("DOUBLE", "float")}[name]
            return T(f"TRY_CAST({args[0].sql} AS {sqlt})", typ, **flags)
        if name == "point":
            self.arity(e, 3)
            for a, x in zip(args, e.args):
                self.expect(a, _NUMERIC, x, "point() takes three numbers")
            return T(f"[{', '.join(f'CAST({a.sql} AS DOUBLE)' for a in args)}]", "list",
                     **flags)
        raise self.err(f"unknown function {e.name!r}" + suggest(e.name, FUNCTIONS), e.pos)

    def arity(self, e: ast.Func, n: int) -> None:
        if len(e.args) != n:
            raise self.err(f"{e.name}() takes {n} argument(s), got {len(e.args)}", e.pos)

    def point(self, t: T, e: ast.Expr) -> str:
        if isinstance(t.ref, NodeVar):
            pos = t.ref.position()
            if pos is None:
                raise self.err(f"type error in `{e.pos.text}`: a {t.ref.label.name} has no "
                               "position", e.pos)
            return pos
        self.expect(t, {"list"}, e, "distance() takes nodes or [x, y, z] points")
        return f"CAST({t.sql} AS DOUBLE[])"

    def aggregate(self, ctx: Ctx, e: ast.Func) -> T:
        if e.star:
            if e.name != "count":
                raise self.err(f"only count takes *, not {e.name}", e.pos)
            return T("count(*)", "int", agg=True)
        self.arity(e, 1)
        a = self.expr(ctx, e.args[0])
        if a.agg:
            raise self.err(f"aggregates do not nest: `{e.pos.text}`", e.pos)
        d = "DISTINCT " if e.distinct else ""
        if e.name == "count" and e.distinct and self.all_scenes and isinstance(a.ref, NodeVar):
            # node ids repeat across scenes: a node is its (scene, id)
            key = f"CASE WHEN {a.sql} IS NULL THEN NULL ELSE [{ctx.scene[0]}, {a.sql}] END"
            return T(f"count(DISTINCT {key})", "int", agg=True, sim=a.sim)
        if e.name == "count":
            return T(f"count({d}{a.sql})", "int", agg=True, sim=a.sim)
        if e.name == "collect":
            v = self.value(a)
            return T(f"coalesce(list({d}{v}) FILTER (WHERE {a.sql} IS NOT NULL), [])", "list",
                     agg=True, sim=a.sim)
        if e.name in ("sum", "avg"):
            self.expect(a, _NUMERIC, e.args[0], f"{e.name}() needs numbers")
            typ = "float" if e.name == "avg" else a.type
            return T(f"{e.name}({d}{a.sql})", typ, agg=True, sim=a.sim)
        if a.type in ("node", "rel"):
            raise self.err(f"type error in `{e.pos.text}`: {e.name}() of a node; use a "
                           "property", e.pos)
        return T(f"{e.name}({d}{a.sql})", a.type, agg=True, sim=a.sim)

    def similarity(self, ctx: Ctx, e: ast.Func) -> T:
        if not 2 <= len(e.args) <= 3:
            raise self.err("similarity(node, text or vector [, space]) takes 2 or 3 arguments",
                           e.pos)
        if self.all_scenes:
            raise self.err("similarity() scores one scene's vectors; it does not go with USE "
                           "SCENES * (search all scenes with herodb.catalog.search_scenes)",
                           e.pos)
        if not ctx.allow_sim:
            raise self.err("similarity() inside OPTIONAL MATCH ... WHERE is not supported; "
                           "filter on it in a WITH", e.pos)
        node = self.expr(ctx, e.args[0])
        if not isinstance(node.ref, NodeVar) or node.ref.label.name in ("Node",):
            raise self.err(f"type error in `{e.pos.text}`: similarity() scores a labelled "
                           "node variable", e.args[0].pos)
        query = self.constant(e.args[1])
        ok = isinstance(query, str) and query.strip() or (
            isinstance(query, list) and query and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in query))
        if not ok:
            raise self.err(f"type error in `{e.pos.text}`: similarity() compares with a "
                           "non-empty text or a vector of numbers", e.args[1].pos)
        space = self.constant(e.args[2]) if len(e.args) == 3 else None
        if space is not None and not isinstance(space, str):
            raise self.err("the embedding space is named by a string", e.args[2].pos)
        key = (node.ref.id, repr((query, space)))
        if key not in ctx.sim_joins:
            table = f"_hql_sim{len(self.sims)}"
            req = SimRequest(table, node.ref.id, query, space)
            self.sims.append(req)
            ctx.pending_sims.append(req)
            ctx.sim_joins[key] = table
        return T(f"{ctx.sim_joins[key]}.score", "float", sim=True)


def name_col(i: int) -> str:
    return f"c{i}"


def _conjuncts(e: ast.Expr) -> list[ast.Expr]:
    if isinstance(e, ast.Binary) and e.op == "AND":
        return _conjuncts(e.left) + _conjuncts(e.right)
    return [e]


def type_of(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "int"
    if isinstance(v, float):
        return "float"
    if isinstance(v, str):
        return "string"
    if isinstance(v, (list, tuple)):
        return "list"
    if isinstance(v, dict):
        return "map"
    return "unsupported"


def _kind(t: str) -> str:
    return {"int": "an integer", "float": "a number", "string": "a string", "bool": "a boolean",
            "list": "a list", "map": "a map", "node": "a node", "rel": "a relationship",
            "null": "null", "any": "a value"}.get(t, t)
