"""Project exceptions. Each carries enough context (table, row, field, position) to act on;
the gRPC server maps each class to one status code (see `grpc_status`)."""
from __future__ import annotations


class HeroDBError(Exception):
    """Base of every error HeroDB raises on purpose."""

    grpc_status = "INTERNAL"


class InvalidArgument(HeroDBError):
    """Bad input from the caller: a field, a row, a file, a query."""

    grpc_status = "INVALID_ARGUMENT"

    def __init__(self, message: str, *, table: str | None = None, row: int | None = None,
                 field: str | None = None, path: str | None = None) -> None:
        where = []
        if path is not None:
            where.append(f"file {path}")
        if table is not None:
            where.append(f"table {table}")
        if row is not None:
            where.append(f"row {row}")
        if field is not None:
            where.append(f"field {field!r}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)
        self.table, self.row, self.field, self.path = table, row, field, path


class ValidationError(InvalidArgument):
    """A scene graph handed to `write_scene` or an import bundle failed validation."""


class NotFound(HeroDBError):
    grpc_status = "NOT_FOUND"


class FailedPrecondition(HeroDBError):
    """The request is well formed but the database state does not allow it
    (schema too new, embedding space mismatch, scene has no nav graph...)."""

    grpc_status = "FAILED_PRECONDITION"


class Aborted(HeroDBError):
    """A write lost a race: the scene moved past the version it expected (retry on the new
    one); nothing was written."""

    grpc_status = "ABORTED"


class ResourceExhausted(HeroDBError):
    """A result or request exceeds a configured limit (rows, bytes)."""

    grpc_status = "RESOURCE_EXHAUSTED"


class DeadlineExceeded(HeroDBError):
    grpc_status = "DEADLINE_EXCEEDED"


class PermissionDenied(HeroDBError):
    """The statement or call is not allowed (a write through read-only SQL, a role too weak)."""

    grpc_status = "PERMISSION_DENIED"


class Unauthenticated(HeroDBError):
    grpc_status = "UNAUTHENTICATED"


class Cancelled(HeroDBError):
    grpc_status = "CANCELLED"


class QueryError(InvalidArgument):
    """An HQL/SQL query that cannot be compiled; `line`/`column` locate it when known."""

    def __init__(self, message: str, *, line: int | None = None, column: int | None = None,
                 snippet: str | None = None) -> None:
        text = message
        if line is not None and column is not None:
            text = f"line {line}, column {column}: {message}"
            if snippet:
                text += "\n" + snippet
        super().__init__(text)
        self.line, self.column, self.snippet = line, column, snippet


class DatabaseLocked(FailedPrecondition):
    """Another process holds the database directory; `holder` has what is known of it
    (`pid`, and `address` when it is a HeroDB server)."""

    def __init__(self, message: str, *, holder: dict | None = None) -> None:
        super().__init__(message)
        self.holder = holder or {}
