"""HQL: a graph query language over HeroDB scene graphs (docs/hql.md)."""
from herodb.query.executor import compile_text, execute, result_key
from herodb.query.parser import parse

__all__ = ["compile_text", "execute", "parse", "result_key"]
