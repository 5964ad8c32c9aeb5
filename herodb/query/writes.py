"""HQL writes, compiled to the typed ops of `herodb.updates` and committed as one version:

    [USE SCENE name] MATCH (o:Object {id: 12}) SET o.movable = false, o.label = 'chair'
    [USE SCENE name] MATCH (o:Object {id: 12}) DELETE o
    [USE SCENE name] CREATE (o:Object {label: 'chair', bbox_min: [x, y, z], bbox_max: [...]})

Values are literals or $parameters. `SET o.movable` -> set_movable (source user),
`o.centroid` -> move_object, `o.bbox_min` + `o.bbox_max` -> move_object, `o.label` /
`o.caption` -> set_label, `DELETE` -> remove_object, `CREATE` -> add_object.
"""
from __future__ import annotations

import functools
import re
from typing import Any

from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedInput

from herodb.errors import QueryError

_GRAMMAR = r"""
start: use_scene? (match_set | match_delete | create)
use_scene: "USE"i "SCENE"i (NAME | STRING | PARAM)
match_set: "MATCH"i node "SET"i assign ("," assign)*
match_delete: "MATCH"i node "DELETE"i NAME
create: "CREATE"i node
node: "(" NAME ":" NAME props? ")"
props: "{" [pair ("," pair)*] "}"
pair: NAME ":" value
assign: NAME "." NAME "=" value
?value: STRING -> string
      | SIGNED_NUMBER -> number
      | TRUE -> true
      | FALSE -> false
      | PARAM -> param
      | "[" [value ("," value)*] "]" -> list
TRUE: "true"i
FALSE: "false"i
PARAM: "$" NAME
NAME.-1: /[A-Za-z_][A-Za-z0-9_]*/
STRING: /'([^'\\]|\\.)*'/ | /"([^"\\]|\\.)*"/
%import common.SIGNED_NUMBER
%import common.WS
%ignore WS
"""
_WRITE_WORD = re.compile(r"\b(SET|DELETE|DETACH|CREATE|MERGE|REMOVE)\b", re.IGNORECASE)
_STRINGS = re.compile(r"'([^'\\]|\\.)*'|\"([^\"\\]|\\.)*\"")
SET_FIELDS = ("movable", "centroid", "bbox_min", "bbox_max", "label", "caption")
CREATE_FIELDS = ("label", "caption", "bbox_min", "bbox_max", "centroid", "room_id", "floor_id",
                 "movable")


def is_write(text: str) -> bool:
    """Whether the query has a write clause (a write keyword outside string literals)."""
    return bool(_WRITE_WORD.search(_STRINGS.sub("''", text)))


@functools.cache
def _lark() -> Lark:
    return Lark(_GRAMMAR, parser="lalr")


class _Values(Transformer):
    def __init__(self, params: dict[str, Any]) -> None:
        super().__init__()
        self.params = params

    def string(self, items):
        return bytes(items[0][1:-1], "utf-8").decode("unicode_escape")

    def number(self, items):
        text = str(items[0])
        return float(text) if any(c in text for c in ".eE") else int(text)

    def true(self, _):
        return True

    def false(self, _):
        return False

    def param(self, items):
        name = str(items[0])[1:]
        if name not in self.params:
            raise QueryError(f"parameter ${name} is not given")
        return self.params[name]

    def list(self, items):
        return [v for v in items if v is not None]


def compile_write(text: str, params: dict[str, Any]) -> tuple[str | None, list[dict]]:
    """(scene name or None for the only scene, ops) of an HQL write."""
    try:
        tree = _Values(params).transform(_lark().parse(text))
    except UnexpectedInput as exc:
        raise QueryError("not an HQL write this version understands (MATCH (o:Object {id: "
                         "N}) SET/DELETE, or CREATE (o:Object {...}))",
                         line=exc.line, column=exc.column,
                         snippet=exc.get_context(text).rstrip()) from None
    scene = None
    body = tree.children[-1]
    if len(tree.children) == 2:
        ref = tree.children[0].children[0]
        scene = str(ref)[1:-1] if isinstance(ref, Token) and ref.type == "STRING" else (
            params.get(str(ref)[1:]) if str(ref).startswith("$") else str(ref))
    var, label, props = _node(body.children[0])
    if body.data == "create":
        bad = sorted(set(props) - set(CREATE_FIELDS))
        if bad:
            raise QueryError(f"CREATE: unknown property {bad[0]!r}; one of "
                             f"{', '.join(CREATE_FIELDS)}")
        return scene, [{"op": "add_object", **props}]
    if set(props) != {"id"}:
        raise QueryError("MATCH of a write names one object by id: (o:Object {id: N})")
    oid = props["id"]
    if body.data == "match_delete":
        if str(body.children[1]) != var:
            raise QueryError(f"DELETE {body.children[1]}: the matched variable is {var}")
        return scene, [{"op": "remove_object", "object_id": oid}]
    return scene, _set_ops(var, oid, body.children[1:])


def _node(node) -> tuple[str, str, dict]:
    var, label = str(node.children[0]), str(node.children[1])
    if label.lower() != "object":
        raise QueryError(f"writes change objects; got label {label!r}")
    props = {}
    if len(node.children) > 2 and node.children[2] is not None:
        for pair in node.children[2].children:
            if pair is not None:
                props[str(pair.children[0])] = pair.children[1]
    return var, label, props


def _set_ops(var: str, oid: Any, assigns) -> list[dict]:
    values: dict[str, Any] = {}
    for a in assigns:
        name, field, value = str(a.children[0]), str(a.children[1]), a.children[2]
        if name != var:
            raise QueryError(f"SET {name}.{field}: the matched variable is {var}")
        if field not in SET_FIELDS:
            raise QueryError(f"SET {var}.{field}: settable properties are "
                             f"{', '.join(SET_FIELDS)}")
        values[field] = value
    ops = []
    if "centroid" in values:
        ops.append({"op": "move_object", "object_id": oid, "centroid": values["centroid"]})
    if "bbox_min" in values or "bbox_max" in values:
        ops.append({"op": "move_object", "object_id": oid, "bbox_min": values.get("bbox_min"),
                    "bbox_max": values.get("bbox_max")})
    if "label" in values or "caption" in values:
        ops.append({"op": "set_label", "object_id": oid,
                    **{k: values[k] for k in ("label", "caption") if k in values}})
    if "movable" in values:
        ops.append({"op": "set_movable", "object_id": oid, "movable": values["movable"],
                    "source": "user"})
    return ops
