"""HQL syntax tree. Every node keeps the (line, column) and source text it came from, so
semantic errors can point at it."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Pos:
    line: int | None = None
    column: int | None = None
    text: str = ""            # the source text of the construct
    start: int = 0            # offsets of that text in the query
    end: int = 0


# -- expressions ----------------------------------------------------------------------------
@dataclass
class Expr:
    pos: Pos = field(default_factory=Pos, kw_only=True, compare=False)


@dataclass
class Literal(Expr):
    value: Any                # None, bool, int, float, str


@dataclass
class Param(Expr):
    name: str


@dataclass
class Var(Expr):
    name: str


@dataclass
class Prop(Expr):
    subject: Expr
    name: str


@dataclass
class Index(Expr):
    subject: Expr
    index: Expr


@dataclass
class ListExpr(Expr):
    items: list[Expr]


@dataclass
class MapExpr(Expr):
    items: dict[str, Expr]


@dataclass
class Unary(Expr):
    op: str                   # "-" | "NOT"
    operand: Expr


@dataclass
class Binary(Expr):
    op: str                   # + - * / % AND OR = <> < <= > >= IN STARTS ENDS CONTAINS
    left: Expr
    right: Expr


@dataclass
class IsNull(Expr):
    operand: Expr
    negated: bool


@dataclass
class Func(Expr):
    name: str                 # lower case
    args: list[Expr]
    distinct: bool = False
    star: bool = False        # count(*)


@dataclass
class Case(Expr):
    whens: list[tuple[Expr, Expr]]
    default: Expr | None


# -- patterns -------------------------------------------------------------------------------
@dataclass
class NodePattern:
    var: str | None
    label: str | None
    props: dict[str, Expr]
    pos: Pos = field(default_factory=Pos, compare=False)


@dataclass
class RelPattern:
    var: str | None
    type: str | None
    direction: str            # "->", "<-" or "-"
    props: dict[str, Expr]
    min_hops: int | None = None     # None, None: a single hop
    max_hops: int | None = None
    variable: bool = False
    pos: Pos = field(default_factory=Pos, compare=False)


@dataclass
class Pattern:
    nodes: list[NodePattern]
    rels: list[RelPattern]    # rels[i] joins nodes[i] and nodes[i + 1]


# -- clauses --------------------------------------------------------------------------------
@dataclass
class Match:
    patterns: list[Pattern]
    where: Expr | None
    optional: bool = False


@dataclass
class Item:
    expr: Expr
    alias: str | None         # None: the column is named after the source text


@dataclass
class SortItem:
    expr: Expr
    descending: bool


@dataclass
class Projection:
    """RETURN (final) or WITH (chaining; its WHERE filters the projected rows)."""
    items: list[Item]
    distinct: bool = False
    order: list[SortItem] = field(default_factory=list)
    skip: Expr | None = None
    limit: Expr | None = None
    where: Expr | None = None
    final: bool = True
    pos: Pos = field(default_factory=Pos, compare=False)


@dataclass
class Call:
    name: str
    args: list[Expr]
    yields: list[tuple[str, str]] | None     # [(column, alias)], None: every column
    where: Expr | None
    pos: Pos = field(default_factory=Pos, compare=False)


Clause = Match | Projection | Call


@dataclass
class Query:
    clauses: list[Clause]
    explain: bool = False
    scene: Expr | None = None        # Literal name or Param
    version: Expr | None = None
    all_scenes: bool = False         # USE SCENES *: every scene's current version
