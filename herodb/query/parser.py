"""HQL text -> syntax tree (herodb.query.ast), with errors that point at the offending token."""
from __future__ import annotations

import difflib
import functools
import re
from pathlib import Path

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import (UnexpectedCharacters, UnexpectedEOF, UnexpectedInput,
                             UnexpectedToken, VisitError)

from herodb.errors import HeroDBError, QueryError
from herodb.query import ast

MAX_QUERY_CHARS = 100_000
MAX_NESTING = 64            # brackets inside brackets (the parse tree is walked recursively)
_ALL_SCENES = "USE SCENES *"
_ESCAPES = {"n": "\n", "t": "\t", "r": "\r", "b": "\b", "f": "\f", "0": "\0"}
# readable names of the grammar's terminals, for "expected ..." messages
_TERMINALS = {"LPAR": "'('", "RPAR": "')'", "LSQB": "'['", "RSQB": "']'", "LBRACE": "'{'",
              "RBRACE": "'}'", "COMMA": "','", "COLON": "':'", "DOT": "'.'", "MINUS": "'-'",
              "PLUS": "'+'", "STAR": "'*'", "NAME": "a name", "STRING": "a string",
              "INT": "an integer", "FLOAT": "a number", "PARAM": "a $parameter",
              "COMP_OP": "a comparison", "ADD_OP": "'+' or '-'", "MUL_OP": "'*', '/' or '%'",
              "LARROW": "'<'", "RARROW": "'>'", "RANGE": "'..'", "SORT_DIR": "ASC or DESC",
              "DISTINCT": "DISTINCT", "OPTIONAL": "OPTIONAL", "$END": "the end of the query"}


@functools.cache
def _lark() -> Lark:
    grammar = (Path(__file__).with_name("grammar.lark")).read_text()
    return Lark(grammar, parser="lalr", propagate_positions=True, maybe_placeholders=True)


def parse(text: str) -> ast.Query:
    if not isinstance(text, str):
        raise QueryError(f"an HQL query is a string, got {type(text).__name__}")
    if len(text) > MAX_QUERY_CHARS:
        raise QueryError(f"the query is longer than {MAX_QUERY_CHARS} characters")
    if not text.strip():
        raise QueryError("the query is empty")
    _check_nesting(text)
    try:
        return _Build(text).transform(_lark().parse(text))
    except UnexpectedInput as exc:
        raise _syntax_error(text, exc) from None
    except VisitError as exc:   # an error raised while building the AST
        if isinstance(exc.orig_exc, HeroDBError):
            raise exc.orig_exc from None
        if isinstance(exc.orig_exc, (RecursionError, ValueError, OverflowError)):
            raise QueryError(f"cannot compile the query: {exc.orig_exc}") from None
        raise
    except RecursionError:
        raise QueryError(f"the query nests too deeply (at most {MAX_NESTING} levels)") from None


def _check_nesting(text: str) -> None:
    """Refuse brackets nested deeper than MAX_NESTING (brackets inside strings count too:
    stricter, never looser)."""
    depth, line, column = 0, 1, 0
    for ch in text:
        column += 1
        if ch == "\n":
            line, column = line + 1, 0
        elif ch in "([{":
            depth += 1
            if depth > MAX_NESTING:
                raise QueryError(f"the query nests brackets deeper than {MAX_NESTING} levels",
                                 line=line, column=column, snippet=caret(text, line, column))
        elif ch in ")]}":
            depth = max(0, depth - 1)


def caret(text: str, line: int | None, column: int | None) -> str | None:
    """The source line and a caret under `column` (both 1-based)."""
    if line is None or column is None:
        return None
    lines = text.splitlines() or [""]
    src = lines[min(line, len(lines)) - 1]
    return f"  {src}\n  {' ' * (column - 1)}^"


def _syntax_error(text: str, exc: UnexpectedInput) -> QueryError:
    line, column = exc.line, exc.column
    at_end = isinstance(exc, UnexpectedEOF) or (isinstance(exc, UnexpectedToken) and
                                                exc.token.type == "$END")
    if at_end or line in (None, -1):
        lines = text.splitlines() or [""]
        line, column = len(lines), len(lines[-1]) + 1
        found = "the end of the query"
    elif isinstance(exc, UnexpectedCharacters):
        found = f"character {text[exc.pos_in_stream]!r}"
    else:
        found = f"{exc.token.value!r}"
    expected = sorted(_expected(exc))
    msg = f"syntax error: unexpected {found}"
    if expected:
        msg += "; expected " + ", ".join(expected[:16]) + (" ..." if len(expected) > 16 else "")
    return QueryError(msg, line=line, column=column, snippet=caret(text, line, column))


def _expected(exc: UnexpectedInput) -> set[str]:
    names = getattr(exc, "expected", None) or getattr(exc, "allowed", None) or set()
    parser = getattr(exc, "interactive_parser", None)
    if parser is not None:                  # exact: the terminals the parser would shift
        try:
            names = parser.accepts() or names
        except UnexpectedInput:
            pass
    out = set()
    for n in names:
        if n in _TERMINALS:
            out.add(_TERMINALS[n])
        elif re.fullmatch(r"[A-Z]+", n) and not n.startswith("_"):
            out.add(n)             # keywords are named after themselves
        elif not n.startswith("__"):
            out.add(n.lower())
    return out


def suggest(name: str, choices: list[str]) -> str:
    """" (did you mean X?)" for the nearest choices, then the list of valid ones."""
    near = difflib.get_close_matches(name, choices, n=3, cutoff=0.5)
    if not near:
        lowered = {c.lower(): c for c in choices}
        near = [lowered[name.lower()]] if name.lower() in lowered else []
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return f"{hint} (valid: {', '.join(choices)})"


def _unquote(token: str) -> str:
    body = token[1:-1]
    return re.sub(r"\\(u[0-9a-fA-F]{4}|.)", _unescape, body, flags=re.DOTALL)


def _unescape(m: re.Match) -> str:
    s = m.group(1)
    if s.startswith("u") and len(s) == 5:
        return chr(int(s[1:], 16))
    return _ESCAPES.get(s, s)


def _name(tok: Token) -> str:
    s = str(tok)
    return s[1:-1] if s.startswith("`") else s


@v_args(meta=True)
class _Build(Transformer):
    """Parse tree -> ast. Rules aliased to an operator with one operand pass it through."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.text = text

    def _pos(self, meta) -> ast.Pos:
        if getattr(meta, "empty", True):
            return ast.Pos()
        return ast.Pos(meta.line, meta.column, self.text[meta.start_pos:meta.end_pos],
                       meta.start_pos, meta.end_pos)

    def _span(self, left: ast.Expr, right: ast.Expr) -> ast.Pos:
        """The position from the start of `left` to the end of `right`."""
        a, b = left.pos, right.pos
        return ast.Pos(a.line, a.column, self.text[a.start:b.end], a.start, b.end)

    # -- query ------------------------------------------------------------------------------
    def start(self, meta, children):
        q = ast.Query([])
        for c in children:
            if c == "EXPLAIN":
                q.explain = True
            elif c == _ALL_SCENES:
                q.all_scenes = True
            elif isinstance(c, tuple):
                q.scene, q.version = c
            else:
                q.clauses.append(c)
        return q

    def explain(self, meta, children):
        return "EXPLAIN"

    def use_scene(self, meta, children):
        return children[0], (children[1] if len(children) > 1 else None)

    def use_all_scenes(self, meta, children):
        return _ALL_SCENES

    def scene_ref(self, meta, children):
        tok = children[0]
        if tok.type == "PARAM":
            return ast.Param(str(tok)[1:], pos=self._pos(meta))
        value = _unquote(str(tok)) if tok.type == "STRING" else _name(tok)
        return ast.Literal(value, pos=self._pos(meta))

    def version_ref(self, meta, children):
        tok = children[0]
        if tok.type == "PARAM":
            return ast.Param(str(tok)[1:], pos=self._pos(meta))
        return ast.Literal(int(tok), pos=self._pos(meta))

    # -- clauses ----------------------------------------------------------------------------
    def match(self, meta, children):
        optional = bool(children) and isinstance(children[0], Token) and \
            children[0].type == "OPTIONAL"
        rest = children[1:] if optional else children
        where = rest[-1] if rest and isinstance(rest[-1], _Where) else None
        patterns = [c for c in rest if isinstance(c, ast.Pattern)]
        return ast.Match(patterns, where.expr if where else None, optional)

    def where(self, meta, children):
        return _Where(children[0])

    def _projection(self, meta, children, final: bool) -> ast.Projection:
        p = ast.Projection([], final=final, pos=self._pos(meta))
        for c in children:
            if isinstance(c, Token) and c.type == "DISTINCT":
                p.distinct = True
            elif isinstance(c, list) and (not c or isinstance(c[0], ast.Item)):
                p.items = c
            elif isinstance(c, _Order):
                p.order = c.items
            elif isinstance(c, _Skip):
                p.skip = c.expr
            elif isinstance(c, _Limit):
                p.limit = c.expr
            elif isinstance(c, _Where):
                p.where = c.expr
        return p

    def with_(self, meta, children):
        return self._projection(meta, children, final=False)

    def return_(self, meta, children):
        return self._projection(meta, children, final=True)

    def proj_items(self, meta, children):
        return list(children)

    def proj_item(self, meta, children):
        return ast.Item(children[0], _name(children[1]) if len(children) > 1 and
                        children[1] is not None else None)

    def order(self, meta, children):
        return _Order(list(children))

    def sort_item(self, meta, children):
        d = children[1] if len(children) > 1 else None
        return ast.SortItem(children[0], d is not None and str(d).upper().startswith("DESC"))

    def skip(self, meta, children):
        return _Skip(children[0])

    def limit(self, meta, children):
        return _Limit(children[0])

    def call(self, meta, children):
        name = _name(children[0])
        args = [c for c in children[1:] if isinstance(c, ast.Expr)]
        y = children[-1] if isinstance(children[-1], _Yield) else None
        return ast.Call(name, args, y.items if y else None, y.where if y else None,
                        pos=self._pos(meta))

    def yield_(self, meta, children):
        items = [c for c in children if isinstance(c, tuple)]
        where = children[-1].expr if isinstance(children[-1], _Where) else None
        return _Yield(items, where)

    def yield_item(self, meta, children):
        col = _name(children[0])
        return col, _name(children[1]) if len(children) > 1 and children[1] is not None else col

    # -- patterns ---------------------------------------------------------------------------
    def pattern(self, meta, children):
        return ast.Pattern([c for c in children if isinstance(c, ast.NodePattern)],
                           [c for c in children if isinstance(c, ast.RelPattern)])

    def node(self, meta, children):
        var, label, props = (children + [None, None, None])[:3]
        return ast.NodePattern(_name(var) if var is not None else None,
                               _name(label) if label is not None else None, props or {},
                               self._pos(meta))

    def props(self, meta, children):
        return dict(c for c in children if c is not None)

    def prop_pair(self, meta, children):
        return _name(children[0]), children[1]

    def rel(self, meta, children):
        left = any(isinstance(c, Token) and c.type == "LARROW" for c in children)
        right = any(isinstance(c, Token) and c.type == "RARROW" for c in children)
        body = next((c for c in children if isinstance(c, ast.RelPattern)), None)
        if left and right:
            raise QueryError("a relationship points one way: use -[]->, <-[]- or -[]-",
                             line=meta.line, column=meta.column,
                             snippet=caret(self.text, meta.line, meta.column))
        rel = body or ast.RelPattern(None, None, "-", {})
        rel.direction = "<-" if left else "->" if right else "-"
        rel.pos = self._pos(meta)
        return rel

    def rel_body(self, meta, children):
        var, typ, hops, props = (children + [None] * 4)[:4]
        rel = ast.RelPattern(_name(var) if var is not None else None,
                             _name(typ) if typ is not None else None, "-", props or {})
        if hops is not None:
            rel.variable, rel.min_hops, rel.max_hops = True, hops[0], hops[1]
        return rel

    def hops(self, meta, children):
        lo, rng, hi = (children + [None] * 3)[:3]
        lo_v = int(lo) if lo is not None else None
        if rng is None:                         # *n is exactly n hops; * alone is 1..
            return (lo_v, lo_v) if lo_v is not None else (1, None)
        return (lo_v if lo_v is not None else 1, int(hi) if hi is not None else None)

    # -- expressions ------------------------------------------------------------------------
    def arith(self, meta, children):
        """operand (operator operand)*, left to right."""
        out = children[0]
        for op, right in zip(children[1::2], children[2::2]):
            out = ast.Binary(str(op), out, right, pos=self._span(out, right))
        return out

    def or_(self, meta, children):
        return self._chain("OR", meta, children)

    def and_(self, meta, children):
        return self._chain("AND", meta, children)

    def _chain(self, op, meta, children):
        out = children[0]
        for right in children[1:]:
            out = ast.Binary(op, out, right, pos=self._span(out, right))
        return out

    def not_(self, meta, children):
        return ast.Unary("NOT", children[0], pos=self._pos(meta))

    def compare(self, meta, children):
        if len(children) == 1:
            return children[0]
        # a < b < c means a < b AND b < c
        parts = [ast.Binary("<>" if str(op) == "!=" else str(op), left, right,
                            pos=self._span(left, right))
                 for left, op, right in zip(children[0::2], children[1::2], children[2::2])]
        return self._chain("AND", meta, parts)

    def neg(self, meta, children):
        return ast.Unary("-", children[0], pos=self._pos(meta))

    def unary(self, meta, children):
        return children[0]

    def is_null(self, meta, children):
        return ast.IsNull(children[0], False, pos=self._pos(meta))

    def is_not_null(self, meta, children):
        return ast.IsNull(children[0], True, pos=self._pos(meta))

    def _binop(op):  # noqa: N805 - a rule-method factory
        def rule(self, meta, children):
            return ast.Binary(op, children[0], children[1], pos=self._pos(meta))
        return rule

    in_ = _binop("IN")
    starts_with = _binop("STARTS WITH")
    ends_with = _binop("ENDS WITH")
    contains = _binop("CONTAINS")

    def prop(self, meta, children):
        return ast.Prop(children[0], _name(children[1]), pos=self._pos(meta))

    def index(self, meta, children):
        return ast.Index(children[0], children[1], pos=self._pos(meta))

    def param(self, meta, children):
        return ast.Param(str(children[0])[1:], pos=self._pos(meta))

    def var(self, meta, children):
        return ast.Var(_name(children[0]), pos=self._pos(meta))

    def func(self, meta, children):
        name = _name(children[0])
        distinct = len(children) > 1 and isinstance(children[1], Token) and \
            children[1].type == "DISTINCT"
        args = [c for c in children[1:] if isinstance(c, ast.Expr)]
        return ast.Func(name.lower(), args, distinct, pos=self._pos(meta))

    def count_star(self, meta, children):
        return ast.Func(_name(children[0]).lower(), [], star=True, pos=self._pos(meta))

    def list_(self, meta, children):
        return ast.ListExpr([c for c in children if c is not None], pos=self._pos(meta))

    def map_(self, meta, children):
        return ast.MapExpr(dict(c for c in children if c is not None), pos=self._pos(meta))

    def map_pair(self, meta, children):
        return _name(children[0]), children[1]

    def case(self, meta, children):
        whens = [c for c in children if isinstance(c, tuple)]
        default = children[-1] if isinstance(children[-1], ast.Expr) else None
        return ast.Case(whens, default, pos=self._pos(meta))

    def when(self, meta, children):
        return children[0], children[1]

    def int_(self, meta, children):
        value = int(children[0])
        if value >= 2 ** 63:
            raise QueryError(f"integer {children[0]} is out of range", line=meta.line,
                             column=meta.column, snippet=caret(self.text, meta.line, meta.column))
        return ast.Literal(value, pos=self._pos(meta))

    def float_(self, meta, children):
        return ast.Literal(float(children[0]), pos=self._pos(meta))

    def string(self, meta, children):
        return ast.Literal(_unquote(str(children[0])), pos=self._pos(meta))

    def true(self, meta, children):
        return ast.Literal(True, pos=self._pos(meta))

    def false(self, meta, children):
        return ast.Literal(False, pos=self._pos(meta))

    def null(self, meta, children):
        return ast.Literal(None, pos=self._pos(meta))


class _Where:
    def __init__(self, expr):
        self.expr = expr


class _Order:
    def __init__(self, items):
        self.items = items


class _Skip(_Where):
    pass


class _Limit(_Where):
    pass


class _Yield:
    def __init__(self, items, where):
        self.items, self.where = items, where
