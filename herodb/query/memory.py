"""Small HQL reads answered in memory, without DuckDB.

A committed scene version never changes, so its node tables and edges are loaded once (from the
same `store.*` views the compiled statement reads; cached in `Database.derived`) and queries of
the shape `MATCH ... [MATCH ...] RETURN ...` whose patterns, conditions and items `plan` accepts
are matched over them with the semantics of the compiled statement (docs/hql.md): the same rows,
in the same Arrow schema (the statement's own, learned on its first run). Everything else runs
as SQL, and so does a match that would build more than BUDGET bindings (DuckDB is faster at
volume) or meets a value whose SQL semantics the matcher does not copy (NaN, integers past
64 bits, mixed-type comparisons)."""
from __future__ import annotations

import operator
import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Any, Callable

import pyarrow as pa
import pyarrow.compute as pc

from herodb.errors import DeadlineExceeded, ResourceExhausted
from herodb.query import ast
from herodb.query.compiler import PARENT_COLUMN, Ctx, NodeVar, _Compiler, type_of
from herodb.query.schema import LABELS, MAX_HOPS, RELS, Label, RelType

BUDGET = 20_000          # bindings one query may build in memory before SQL answers it
MAX_TABLE = 100_000      # rows of one view a snapshot holds; a bigger layer stays in SQL
_INT64 = (-2**63, 2**63 - 1)
_SCALAR = {"int", "float", "string", "bool", "null"}
_CMP: dict[str, Callable[[Any, Any], bool]] = {
    "=": operator.eq, "<>": operator.ne, "<": operator.lt, "<=": operator.le,
    ">": operator.gt, ">=": operator.ge}


class Fallback(Exception):
    """These values (or this much work) are for the SQL statement."""


class NotPlanned(Exception):
    """The query has a construct the in-memory matcher does not answer."""


# -- the loaded scene version ---------------------------------------------------------------
class Rows:
    """One store view's rows of a version, as Python lists per column (converted on use)."""

    def __init__(self, table: pa.Table) -> None:
        self.table = table
        self._cols: dict[str, list] = {}
        self.has_nan = any(
            pc.any(pc.is_nan(col)).as_py() for name, col in zip(table.column_names,
                                                                  table.columns)
            if pa.types.is_floating(col.type))

    def col(self, name: str) -> list:
        values = self._cols.get(name)
        if values is None:
            values = self._cols[name] = self.table.column(name).to_pylist()
        return values


class Nodes(Rows):
    """The nodes of one label: ids, id -> row, and ids grouped by a column."""

    def __init__(self, table: pa.Table, id_column: str) -> None:
        super().__init__(table)
        self.ids = self.col(id_column)
        self.row = {i: k for k, i in enumerate(self.ids)}
        self.unique = len(self.row) == len(self.ids)
        self._by: dict[str, dict[Any, list]] = {}

    def value(self, column: str, node_id: int) -> Any:
        return self.col(column)[self.row[node_id]]

    def by(self, column: str) -> dict[Any, list]:
        groups = self._by.get(column)
        if groups is None:
            groups = defaultdict(list)
            for node_id, v in zip(self.ids, self.col(column)):
                if v is not None:
                    groups[v].append(node_id)
            groups = self._by[column] = dict(groups)
        return groups


class Snapshot:
    """The node tables and edges of one committed scene version, each loaded on first use by
    `load(view name, at most rows)` (None: it has more; then SQL answers what needs it)."""

    def __init__(self, load: Callable[[str, int], pa.Table | None]) -> None:
        self._load = load
        self._nodes: dict[str, Nodes | None] = {}
        self._edges: Rows | None = None
        self._big_edges = False
        self._adjacency: dict[tuple, tuple[dict, dict]] = {}
        self._lock = threading.Lock()

    def nodes(self, label: Label) -> Nodes:
        if label.table not in self._nodes:
            with self._lock:
                if label.table not in self._nodes:
                    rows = self._load(label.table, MAX_TABLE)
                    self._nodes[label.table] = None if rows is None else \
                        Nodes(rows, label.props["id"][0])
        found = self._nodes[label.table]
        if found is None or not found.unique or found.has_nan:
            raise Fallback
        return found

    def edges(self) -> Rows:
        if self._edges is None and not self._big_edges:
            with self._lock:
                if self._edges is None and not self._big_edges:
                    rows = self._load("edges", MAX_TABLE)
                    self._big_edges = rows is None
                    self._edges = None if rows is None else Rows(rows)
        if self._edges is None or self._edges.has_nan:
            raise Fallback
        return self._edges

    def adjacency(self, kinds: tuple[str, ...], undirected: bool) -> tuple[dict, dict]:
        """(out, in): node -> [(other end, edge row)] over the edges of `kinds`, as the
        compiler's edge CTE lists them (both ways when undirected, a loop twice)."""
        key = (kinds, undirected)
        found = self._adjacency.get(key)
        if found is None:
            e = self.edges()
            out: dict[int, list] = defaultdict(list)
            inn: dict[int, list] = defaultdict(list)
            for i, (a, b, k) in enumerate(zip(e.col("src"), e.col("dst"), e.col("kind"))):
                if k in kinds:
                    out[a].append((b, i))
                    inn[b].append((a, i))
                    if undirected:
                        out[b].append((a, i))
                        inn[a].append((b, i))
            found = self._adjacency[key] = (dict(out), dict(inn))
        return found


# -- running --------------------------------------------------------------------------------
class Env:
    """One run: the snapshot, the parameter values, and the limits."""

    def __init__(self, snap: Snapshot, params: dict[str, Any], deadline: float) -> None:
        self.snap, self.params, self.deadline = snap, params, deadline
        self.made = 0

    def grow(self, n: int) -> None:
        self.made += n
        if self.made > BUDGET:
            raise Fallback
        if time.monotonic() > self.deadline:
            raise DeadlineExceeded("the query ran past its timeout")


Row = list
Step = Callable[[list[Row], Env], list[Row]]
Fn = Callable[[Row, Env], Any]


@dataclass
class Plan:
    steps: list[Step]
    width: int
    project: Callable[[list[Row], Env], list[list]]
    schema: pa.Schema | None = None       # the statement's result schema, once it has run

    def run(self, snap: Snapshot, params: dict[str, Any], max_rows: int,
            deadline: float) -> pa.Table:
        if self.schema is None:
            raise Fallback
        _check_values(params.values())
        env = Env(snap, params, deadline)
        rows: list[Row] = [[None] * self.width]
        for step in self.steps:
            rows = step(rows, env)
        out = self.project(rows, env)
        if len(out) > max_rows:
            raise ResourceExhausted(f"the result has more than {max_rows} rows; add a LIMIT "
                                    "or aggregate")
        columns = list(zip(*out)) if out else [()] * len(self.schema)
        return pa.Table.from_arrays([pa.array(list(c), f.type) for c, f in
                                     zip(columns, self.schema)], schema=self.schema)


def _check_values(values) -> None:
    for v in values:
        if isinstance(v, float) and v != v:
            raise Fallback
        if isinstance(v, int) and not isinstance(v, bool) and not _INT64[0] <= v <= _INT64[1]:
            raise Fallback
        if isinstance(v, list):
            _check_values(v)


# -- planning -------------------------------------------------------------------------------
@dataclass
class _Var:
    slot: int
    label: Label | None = None    # a node's
    rel: RelType | None = None    # a relationship's
    how: str = ""                 # how a relationship joins: edge, parent, passes or var

    @property
    def kind(self) -> str:
        return "node" if self.label is not None else "rel"


@dataclass
class _Item:
    key: Fn                       # its value (a node: its id), for grouping and sorting
    out: Fn                       # what the result holds (a node: the struct of its properties)
    type: str
    agg: str | None = None        # count(*), count, count distinct, min, max


def plan(tree: ast.Query, params: dict[str, Any], text: str) -> Plan | None:
    """The in-memory plan of a compiled query, or None when it has a construct the matcher
    does not answer (then SQL does). Depends on the parameters' types only, and on the values
    of LIMIT and SKIP (the compile cache keys on both)."""
    if tree.explain or tree.all_scenes or not tree.clauses:
        return None
    *matches, last = tree.clauses
    if not matches or not isinstance(last, ast.Projection) or not last.final or not all(
            isinstance(m, ast.Match) and not m.optional for m in matches):
        return None
    try:
        return _Planner(params, text).run(matches, last)   # type: ignore[arg-type]
    except NotPlanned:
        return None


class _Planner:
    def __init__(self, params: dict[str, Any], text: str) -> None:
        self.params = params
        self.compiler = _Compiler(params, text)      # for its label inference only
        self.vars: dict[str, _Var] = {}
        self.width = 0
        self.steps: list[Step] = []

    def new(self, **kw) -> _Var:
        self.width += 1
        return _Var(self.width - 1, **kw)

    def run(self, matches: list[ast.Match], ret: ast.Projection) -> Plan:
        for m in matches:
            self.match(m)
        return Plan(self.steps, self.width, self.projection(ret))

    # -- MATCH ------------------------------------------------------------------------------
    def match(self, m: ast.Match) -> None:
        """The match's steps, each followed by the conditions (property maps, WHERE
        conjuncts) whose variables are all bound by then."""
        assigned = {v.slot for v in self.vars.values()}
        conds: list[tuple[Fn, set[int]]] = []
        edges: list[tuple[str, int, int]] = []       # (edge kind, end slot, end slot)
        steps: list[tuple[Step, set[int]]] = []
        for p in m.patterns:
            for step, slots in self.pattern(p, conds, edges, assigned):
                assigned |= slots
                steps.append((step, set(assigned)))
        for e in _conjuncts(m.where) if m.where is not None else []:
            fn, t = self.value(e)
            if t not in ("bool", "null"):
                raise NotPlanned
            conds.append((fn, self.slots_of(e)))
        done: set[int] = set()
        for step, bound in steps:
            self.steps.append(step)
            ready = [i for i, (_, needs) in enumerate(conds) if i not in done and needs <= bound]
            done.update(ready)
            if ready:
                self.steps.append(_filter([conds[i][0] for i in ready]))

    def pattern(self, p: ast.Pattern, conds: list, edges: list, assigned: set[int]):
        """(step, slots it binds) for one pattern: seed one node, then walk out from it."""
        scope = {n: NodeVar(v.label, {}) for n, v in self.vars.items() if v.label is not None}
        labels = self.compiler.infer_labels(Ctx(dict(scope)), p)
        nodes: list[_Var] = []
        for n, lab in zip(p.nodes, labels):
            v = self.vars.get(n.var) if n.var else None
            if v is None:
                v = self.new(label=LABELS[lab])
                if n.var:
                    self.vars[n.var] = v
            if v.label is None:
                raise NotPlanned
            nodes.append(v)
            for prop, e in n.props.items():
                col, typ = v.label.props[prop]
                conds.append((self.equality(_node_prop(v.label, col, v.slot), typ, e),
                              {v.slot} | self.slots_of(e)))
        start = self.start(p, nodes, assigned)
        out = [(self.seed(p.nodes[start], nodes[start], nodes[start].slot in assigned),
                {nodes[start].slot})]
        known = assigned | {nodes[start].slot}
        order = [(i, i + 1) for i in range(start, len(p.rels))] + \
                [(i + 1, i) for i in range(start - 1, -1, -1)]
        for frm, to in order:
            i = min(frm, to)
            rel = self.relationship(p.rels[i])
            step = self.hop(p.rels[i], rel, (nodes[i], nodes[i + 1]), frm < to,
                            nodes[to].slot in known, edges)
            known |= {nodes[to].slot, rel.slot}
            out.append((step, {nodes[to].slot, rel.slot}))
            props = self.rel_props(rel)
            for prop, e in p.rels[i].props.items():
                if prop not in props:
                    raise NotPlanned
                fn, typ = props[prop]
                conds.append((self.equality(fn, typ, e), {rel.slot} | self.slots_of(e)))
        return out

    def relationship(self, r: ast.RelPattern) -> _Var:
        rel = RELS[r.type]     # type: ignore[index]
        if r.var in self.vars:
            raise NotPlanned
        v = self.new(rel=rel, how="passes" if rel.name == "PASSES" else
                     "var" if r.variable else "")
        if r.var:
            self.vars[r.var] = v
        return v

    def start(self, p: ast.Pattern, nodes: list[_Var], assigned: set[int]) -> int:
        """Where the walk starts: at a node bound before, else at one with a constant id."""
        for i, v in enumerate(nodes):
            if v.slot in assigned:
                return i
        for i, n in enumerate(p.nodes):
            if "id" in n.props and isinstance(n.props["id"], (ast.Literal, ast.Param)):
                return i
        return 0

    def seed(self, n: ast.NodePattern, v: _Var, bound: bool) -> Step:
        if bound:
            return _identity
        label, slot = v.label, v.slot
        key = n.props.get("id")
        lookup = self.value(key)[0] if isinstance(key, (ast.Literal, ast.Param)) else None

        def seed(rows: list[Row], env: Env) -> list[Row]:
            if not rows:
                return rows
            nodes = env.snap.nodes(label)      # type: ignore[arg-type]
            ids = nodes.ids if lookup is None else _lookup(nodes, lookup(rows[0], env))
            env.grow(len(rows) * len(ids))
            out = []
            for r in rows:
                for i in ids:
                    nr = r.copy()
                    nr[slot] = i
                    out.append(nr)
            return out
        return seed

    def hop(self, r: ast.RelPattern, rel: _Var, ends: tuple[_Var, _Var], rightward: bool,
            target_bound: bool, edges: list) -> Step:
        """Bind the relationship between the pattern's left and right node (ends), walking
        from the right one when not `rightward`, as the compiler joins it."""
        x, y = (0, 1) if rightward else (1, 0)
        walk, unique = self.walker(r, rel, ends, x, edges)
        target, x_slot, y_slot, rel_slot = ends[y].label, ends[x].slot, ends[y].slot, rel.slot

        def hop(rows: list[Row], env: Env) -> list[Row]:
            out = []
            targets = None if target_bound else env.snap.nodes(target).row  # type: ignore
            for row in rows:
                for other, val in walk(row[x_slot], env):
                    if targets is None:
                        if other != row[y_slot]:
                            continue
                        nr = row.copy()
                    else:
                        if other not in targets:
                            continue
                        nr = row.copy()
                        nr[y_slot] = other
                    nr[rel_slot] = val
                    if unique is None or unique(nr):
                        out.append(nr)
            env.grow(len(out))
            return out
        return hop

    def walker(self, r: ast.RelPattern, v: _Var, ends: tuple[_Var, _Var], x: int,
               edges: list):
        """walk(node id, env) -> [(other end, relationship value)] from end x, and the
        edge-uniqueness check of the hop (or None)."""
        rel: RelType = v.rel      # type: ignore[assignment]
        names = (ends[0].label.name, ends[1].label.name)      # type: ignore[union-attr]
        tail, head = (1, 0) if r.direction == "<-" else (0, 1)
        if v.how == "passes":
            if set(names) != {"NavNode", "Object"}:
                raise NotPlanned
            nav = names.index("NavNode")
            return _passes(ends[nav].label, x == nav), None     # type: ignore[arg-type]
        if v.how == "var":
            return _var_length(r, rel, forward=(not rel.inverse) == (x == tail)), None
        if rel.name in ("CONTAINS", "IN"):
            parent, child = (head, tail) if rel.inverse else (tail, head)
            if r.direction == "-" and (names[child], names[parent]) in PARENT_COLUMN:
                parent, child = child, parent
            fk = PARENT_COLUMN.get((names[parent], names[child]))
            if fk is not None:
                v.how = "parent"
                unique = _unique("contains", ends[parent].slot, ends[child].slot, edges)
                return _parent(ends[child].label, fk, x == parent), unique  # type: ignore
        v.how = "edge"
        undirected = rel.undirected or r.direction == "-"
        a = head if rel.inverse else tail
        unique = _unique(rel.edge_kinds[0], ends[0].slot, ends[1].slot, edges)
        return _edge(rel.edge_kinds, undirected, x == a), unique

    # -- values -----------------------------------------------------------------------------
    def rel_props(self, v: _Var) -> dict[str, tuple[Fn, str]]:
        slot = v.slot
        if v.how == "var":
            return {"hops": ((lambda row, env: row[slot]), "int")}
        if v.how != "edge":
            return {}
        return {prop: (_edge_prop(col, slot), typ)
                for prop, (col, typ) in v.rel.props.items()}     # type: ignore[union-attr]

    def slots_of(self, e: ast.Expr) -> set[int]:
        return {self.known(n).slot for n in _names(e)}

    def equality(self, fn: Fn, typ: str, e: ast.Expr) -> Fn:
        other, t = self.value(e)
        if typ not in _SCALAR or t not in _SCALAR:
            raise NotPlanned
        return lambda row, env: _compare("=", fn(row, env), other(row, env))

    def value(self, e: ast.Expr) -> tuple[Fn, str]:
        """A closure computing `e` on a binding row with SQL's null semantics, and its type."""
        if isinstance(e, ast.Literal):
            v = e.value
            if isinstance(v, float) and v != v:
                raise NotPlanned
            return (lambda row, env: v), type_of(v)
        if isinstance(e, ast.Param):
            name, t = e.name, type_of(self.params.get(e.name))
            if t not in _SCALAR:
                raise NotPlanned
            return (lambda row, env: env.params[name]), t
        if isinstance(e, ast.Var):
            slot, kind = self.known(e.name).slot, self.known(e.name).kind
            return (lambda row, env: row[slot]), kind
        if isinstance(e, ast.Prop) and isinstance(e.subject, ast.Var):
            v = self.known(e.subject.name)
            if v.label is not None:
                col, typ = v.label.props[e.name]
                return _node_prop(v.label, col, v.slot), typ
            props = self.rel_props(v)
            if e.name not in props:
                raise NotPlanned
            return props[e.name]
        if isinstance(e, ast.Unary) and e.op == "-" and isinstance(e.operand, (ast.Literal,
                                                                             ast.Param)):
            fn, t = self.value(e.operand)        # a negative constant; columns stay in SQL
            if t not in ("int", "float", "null"):
                raise NotPlanned
            return (lambda row, env: _negative(fn(row, env))), t
        if isinstance(e, ast.Unary) and e.op == "NOT":
            fn, _ = self.value(e.operand)
            return (lambda row, env: _not(fn(row, env))), "bool"
        if isinstance(e, ast.IsNull):
            fn, _ = self.value(e.operand)
            neg = e.negated
            return (lambda row, env: (fn(row, env) is None) != neg), "bool"
        if isinstance(e, ast.Func) and e.name == "id" and len(e.args) == 1 and not e.distinct:
            fn, t = self.value(e.args[0])
            if t != "node":
                raise NotPlanned
            return fn, "int"
        if isinstance(e, ast.Binary):
            return self.binary(e)
        raise NotPlanned

    def binary(self, e: ast.Binary) -> tuple[Fn, str]:
        op = e.op
        if op == "IN":
            x, tx = self.value(e.left)
            items = self.listed(e.right)
            if tx not in _SCALAR:
                raise NotPlanned
            return (lambda row, env: _contains(items(row, env), x(row, env))), "bool"
        a, ta = self.value(e.left)
        b, tb = self.value(e.right)
        if op in ("AND", "OR"):
            f = _and if op == "AND" else _or
            return (lambda row, env: f(a(row, env), b(row, env))), "bool"
        if op in _CMP and ({ta, tb} <= _SCALAR or (ta == tb == "node" and op in ("=", "<>"))):
            return (lambda row, env: _compare(op, a(row, env), b(row, env))), "bool"
        if op in ("STARTS WITH", "ENDS WITH", "CONTAINS") and {ta, tb} <= {"string", "null"}:
            f = {"STARTS WITH": str.startswith, "ENDS WITH": str.endswith,
                 "CONTAINS": str.__contains__}[op]
            return (lambda row, env: _strings(f, a(row, env), b(row, env))), "bool"
        raise NotPlanned

    def listed(self, e: ast.Expr) -> Fn:
        """The right side of IN: a list literal or a list parameter."""
        if isinstance(e, ast.Param) and isinstance(self.params.get(e.name), list):
            name = e.name
            return lambda row, env: env.params[name]
        if isinstance(e, ast.ListExpr):
            fns = [self.value(i) for i in e.items]
            if any(t not in _SCALAR for _, t in fns):
                raise NotPlanned
            return lambda row, env: [f(row, env) for f, _ in fns]
        raise NotPlanned

    def known(self, name: str) -> _Var:
        v = self.vars.get(name)
        if v is None:
            raise NotPlanned
        return v

    # -- RETURN -----------------------------------------------------------------------------
    def projection(self, p: ast.Projection) -> Callable[[list[Row], Env], list[list]]:
        items = [self.item(i.expr) for i in p.items]
        names = [i.alias or " ".join(i.expr.pos.text.split()) or f"column{k}"
                 for k, i in enumerate(p.items)]
        agg = any(i.agg for i in items)
        if (agg or p.distinct) and any(i.type not in _SCALAR | {"node"} for i in items
                                       if not i.agg):
            raise NotPlanned
        hidden, sort = self.order(p, items, names, agg)
        limit, skip = self.count(p.limit), self.count(p.skip) or 0

        def project(rows: list[Row], env: Env) -> list[list]:
            extra: list[list] = []      # hidden sort values (none with aggregates)
            if agg:
                table = _grouped(rows, env, items)
            else:
                if p.distinct:
                    rows = _distinct(rows, env, items)
                table = [[i.out(r, env) for i in items] for r in rows]
                extra = [[fn(r, env) for fn in hidden] for r in rows]
            if sort:
                order = list(range(len(table)))
                for on_hidden, k, desc in reversed(sort):
                    col = extra if on_hidden else table
                    order.sort(key=lambda j: _sort_key(col[j][k]), reverse=desc)
                table = [table[j] for j in order]
            return table[skip:None if limit is None else skip + limit]
        return project

    def item(self, e: ast.Expr) -> _Item:
        """A RETURN item whose type comes from the store's columns (so the statement's schema
        fits every run): properties, variables, id(), conditions, count/min/max of those."""
        if isinstance(e, ast.Func) and e.name in ("count", "min", "max"):
            if e.star:
                return _Item(_one, _one, "int", "count(*)")
            if len(e.args) != 1:
                raise NotPlanned
            fn, t = self.value(e.args[0])
            if t not in _SCALAR | {"node"} or (e.name != "count" and t == "node"):
                raise NotPlanned
            return _Item(fn, fn, "int" if e.name == "count" else t,
                         e.name + (" distinct" if e.distinct and e.name == "count" else ""))
        if isinstance(e, ast.Var):
            v = self.known(e.name)
            slot = v.slot
            key: Fn = lambda row, env: row[slot]     # noqa: E731
            return _Item(key, self.struct(v), v.kind)
        if isinstance(e, (ast.Literal, ast.Param)):
            raise NotPlanned
        fn, t = self.value(e)
        if t == "list" and not isinstance(e, ast.Prop) or t == "null":
            raise NotPlanned
        return _Item(fn, fn, t)

    def struct(self, v: _Var) -> Fn:
        """A node or relationship as the compiler returns it: a struct of its properties."""
        slot = v.slot
        if v.label is not None:
            label = v.label
            cols = [(p, c) for p, (c, _) in label.props.items()]

            def node(row: Row, env: Env) -> dict:
                nodes = env.snap.nodes(label)
                k = nodes.row[row[slot]]
                return {p: nodes.col(c)[k] for p, c in cols}
            return node
        props = list(self.rel_props(v).items())
        name = v.rel.name      # type: ignore[union-attr]

        def rel(row: Row, env: Env) -> dict:
            return {"type": name, **{p: fn(row, env) for p, (fn, _) in props}}
        return rel

    def order(self, p: ast.Projection, items: list[_Item], names: list[str], agg: bool
              ) -> tuple[list[Fn], list[tuple[bool, int, bool]]]:
        """ORDER BY as the compiler resolves it: (expressions over the binding rows, sort keys
        (on such an expression?, column, descending))."""
        hidden: list[Fn] = []
        sort: list[tuple[bool, int, bool]] = []
        by_name = {n: i for i, n in enumerate(names)}
        texts = {" ".join(it.expr.pos.text.split()): i for i, it in enumerate(p.items)}
        for s in p.order:
            text = " ".join(s.expr.pos.text.split())
            if isinstance(s.expr, ast.Var) and s.expr.name in by_name:
                col = by_name[s.expr.name]
            elif text in texts:
                col = texts[text]
            else:
                if _names(s.expr) & set(by_name):
                    raise NotPlanned
                fn, t = self.value(s.expr)
                if t not in _SCALAR:
                    raise NotPlanned
                if not (p.distinct or agg):   # else a constant (the compiler allows no more)
                    hidden.append(fn)
                    sort.append((True, len(hidden) - 1, s.descending))
                continue
            if items[col].type not in _SCALAR:
                raise NotPlanned
            sort.append((False, col, s.descending))
        return hidden, sort

    def count(self, e: ast.Expr | None) -> int | None:
        if e is None:
            return None
        v = e.value if isinstance(e, ast.Literal) else \
            self.params.get(e.name) if isinstance(e, ast.Param) else None
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise NotPlanned
        return v


# -- joins ----------------------------------------------------------------------------------
def _unique(kind: str, s1: int, s2: int, edges: list) -> Callable[[Row], bool] | None:
    """One edge once per MATCH: the compiler's NOT (same two ends) against the earlier hops of
    the same edge kind."""
    earlier = [(a, b) for k, a, b in edges if k == kind]
    edges.append((kind, s1, s2))
    if not earlier:
        return None

    def unique(row: Row) -> bool:
        p, q = row[s1], row[s2]
        return not any((p == row[a] and q == row[b]) or (p == row[b] and q == row[a])
                       for a, b in earlier)
    return unique


def _edge(kinds: tuple[str, ...], undirected: bool, forward: bool):
    def edge(node: int, env: Env) -> list:
        out, inn = env.snap.adjacency(kinds, undirected)
        return (out if forward else inn).get(node, [])
    return edge


def _parent(child: Label, fk: str, downward: bool):
    def parent(node: int, env: Env) -> list:
        nodes = env.snap.nodes(child)
        if downward:
            return [(c, c) for c in nodes.by(fk).get(node, [])]
        up = nodes.value(fk, node)
        return [] if up is None else [(up, node)]
    return parent


def _passes(nav: Label, from_nav: bool):
    def passes(node: int, env: Env) -> list:
        nodes = env.snap.nodes(nav)
        if from_nav:
            obj = nodes.value("object_id", node)
            return [] if obj is None else [(obj, node)]
        return [(n, n) for n in nodes.by("object_id").get(node, [])]
    return passes


def _var_length(r: ast.RelPattern, rel: RelType, forward: bool):
    """Fewest hops from a node to each node within the bounds: the compiler's recursive walk
    over the edge CTE (steps a -> b, or b -> a for IN), read forward from the tail or
    backward from the head."""
    lo = r.min_hops if r.min_hops is not None else 1
    hi = r.max_hops if r.max_hops is not None else MAX_HOPS
    undirected = rel.undirected or r.direction == "-"
    kinds = rel.edge_kinds

    def var(node: int, env: Env) -> list:
        out, inn = env.snap.adjacency(kinds, undirected)
        nxt = out if forward else inn
        dist = {node: 0}
        frontier = [node]
        for d in range(1, hi + 1):
            found = []
            for n in frontier:
                for m, _ in nxt.get(n, ()):
                    if m not in dist:
                        dist[m] = d
                        found.append(m)
            env.grow(len(found))
            if not found:
                break
            frontier = found
        return [(n, d) for n, d in dist.items() if d >= lo and (d > 0 or lo == 0)]
    return var


# -- RETURN ---------------------------------------------------------------------------------
def _grouped(rows: list[Row], env: Env, items: list[_Item]) -> list[list]:
    """GROUP BY ALL: one line per distinct key of the items that do not aggregate (one line
    in all when every item aggregates)."""
    keys = [i for i in items if not i.agg]
    groups: dict[tuple, list[Row]] = {}
    for r in rows:
        groups.setdefault(tuple(i.key(r, env) for i in keys), []).append(r)
    if not keys and not groups:
        groups[()] = []
    return [[_aggregate(i, members, env) if i.agg else i.out(members[0], env) for i in items]
            for members in groups.values()]


def _aggregate(item: _Item, rows: list[Row], env: Env) -> Any:
    if item.agg == "count(*)":
        return len(rows)
    values = [v for v in (item.key(r, env) for r in rows) if v is not None]
    if item.agg == "count":
        return len(values)
    if item.agg == "count distinct":
        return len(set(values))
    if not values:
        return None
    return min(values) if item.agg == "min" else max(values)


def _distinct(rows: list[Row], env: Env, items: list[_Item]) -> list[Row]:
    seen: set[tuple] = set()
    out = []
    for r in rows:
        key = tuple(i.key(r, env) for i in items)
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def _lookup(nodes: Nodes, v: Any) -> list:
    """The node whose id equals a constant, as SQL compares: [] for null or no such node."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return []
    if isinstance(v, float):
        if abs(v) >= 2**53:        # DuckDB compares as doubles; ids that big are not copied
            raise Fallback
        if not v.is_integer():
            return []
        v = int(v)
    return [v] if v in nodes.row else []


def _one(row: Row, env: Env) -> int:
    return 1


# -- helpers --------------------------------------------------------------------------------
def _identity(rows: list[Row], env: Env) -> list[Row]:
    return rows


def _filter(fns: list[Fn]) -> Step:
    def keep(rows: list[Row], env: Env) -> list[Row]:
        return [r for r in rows if all(f(r, env) is True for f in fns)]
    return keep


def _node_prop(label: Label, col: str, slot: int) -> Fn:
    def prop(row: Row, env: Env) -> Any:
        return env.snap.nodes(label).value(col, row[slot])
    return prop


def _edge_prop(col: str, slot: int) -> Fn:
    def prop(row: Row, env: Env) -> Any:
        return env.snap.edges().col(col)[row[slot]]
    return prop


def _names(e: Any) -> set[str]:
    """The variables an expression names."""
    if isinstance(e, ast.Var):
        return {e.name}
    if isinstance(e, ast.Expr):
        return set().union(*(_names(getattr(e, f)) for f in e.__dataclass_fields__
                             if f != "pos"))
    if isinstance(e, (list, tuple)):
        return set().union(*(_names(x) for x in e))
    if isinstance(e, dict):
        return set().union(*(_names(x) for x in e.values()))
    return set()


def _conjuncts(e: ast.Expr) -> list[ast.Expr]:
    if isinstance(e, ast.Binary) and e.op == "AND":
        return _conjuncts(e.left) + _conjuncts(e.right)
    return [e]


def _compare(op: str, a: Any, b: Any) -> bool | None:
    if a is None or b is None:
        return None
    if type(a) is not type(b):
        if isinstance(a, bool) or isinstance(b, bool) or not (
                isinstance(a, (int, float)) and isinstance(b, (int, float))):
            raise Fallback
        a, b = float(a), float(b)           # DuckDB compares BIGINT with DOUBLE as DOUBLE
    return _CMP[op](a, b)


def _negative(v: Any) -> Any:
    if v is None:
        return None
    if isinstance(v, int) and -v > _INT64[1]:
        raise Fallback                          # DuckDB's overflow error
    return -v


def _not(v: Any) -> bool | None:
    return None if v is None else not v


def _and(a: Any, b: Any) -> bool | None:
    if a is False or b is False:
        return False
    return None if a is None or b is None else True


def _or(a: Any, b: Any) -> bool | None:
    if a is True or b is True:
        return True
    return None if a is None or b is None else False


def _contains(items: list | None, x: Any) -> bool | None:
    """DuckDB's list_contains: null for a null value, nulls in the list never match."""
    if items is None or x is None:
        return None
    return any(_compare("=", i, x) for i in items if i is not None)


def _strings(f: Callable[[str, str], bool], a: Any, b: Any) -> bool | None:
    return None if a is None or b is None else f(a, b)


def _sort_key(v: Any) -> tuple:
    """ASC NULLS LAST; reversed for DESC, which puts nulls first, as the compiler orders."""
    return (1,) if v is None else (0, v)
