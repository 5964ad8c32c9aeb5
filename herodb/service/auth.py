"""Bearer-token authorisation with roles.

The token file holds one `TOKEN ROLE` pair a line (`#` starts a comment); roles are ordered
read < write < admin. Tokens are compared with `hmac.compare_digest` against every entry (no
early exit, so timing reveals neither a match nor a prefix) and never logged."""
from __future__ import annotations

import contextvars
import hmac
import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import grpc

from herodb.errors import InvalidArgument

log = logging.getLogger(__name__)

ROLES = ("read", "write", "admin")
_SERVICE = "/herodb.v1.HeroDB/"
# The role each method needs; anything of herodb.v1 not listed needs `read`.
REQUIRED_ROLE = {
    "StartIngest": "write", "IngestFrames": "write", "CancelJob": "write",
    "UpdateScene": "write", "ReportInteraction": "write",
    "DeleteScene": "admin",
}
# Open to anyone: load balancers probe health without credentials, and reflection only
# describes the public contract.
PUBLIC_PREFIXES = ("/grpc.health.v1.Health/", "/grpc.reflection.")
# The role of the call being served (None: the server authenticates nobody, all is open).
CALLER_ROLE: contextvars.ContextVar[str | None] = contextvars.ContextVar("herodb_role",
                                                                        default=None)


@dataclass(frozen=True)
class TokenStore:
    entries: tuple[tuple[bytes, str], ...]

    @classmethod
    def load(cls, path: str | Path) -> "TokenStore":
        p = Path(path)
        try:
            lines = p.read_text().splitlines()
        except OSError as exc:
            raise InvalidArgument(f"cannot read the token file: {exc.strerror}",
                                  path=str(p)) from None
        entries = []
        for n, line in enumerate(lines, 1):
            body = line.split("#", 1)[0].strip()
            if not body:
                continue
            parts = body.split()
            if len(parts) != 2 or parts[1] not in ROLES:
                # never echo the line: it holds a secret
                raise InvalidArgument(f"line {n}: expected `TOKEN ROLE` with ROLE one of "
                                      f"{', '.join(ROLES)}", path=str(p))
            entries.append((parts[0].encode(), parts[1]))
        if not entries:
            raise InvalidArgument("the token file holds no tokens", path=str(p))
        return cls(tuple(entries))

    def role_of(self, token: str) -> str | None:
        given = token.encode()
        found = None
        for secret, role in self.entries:
            if hmac.compare_digest(secret, given) and found is None:
                found = role
        return found


def allows(role: str, needed: str) -> bool:
    return ROLES.index(role) >= ROLES.index(needed)


def required_role(method: str) -> str | None:
    """The role `method` needs, or None for public methods."""
    if method.startswith(PUBLIC_PREFIXES):
        return None
    if method.startswith(_SERVICE):
        return REQUIRED_ROLE.get(method[len(_SERVICE):], "read")
    return "admin"   # an unknown service: only the strongest role gets as far as UNIMPLEMENTED


def _bearer(metadata) -> str | None:
    for key, value in metadata or ():
        if key == "authorization":
            scheme, _, token = value.partition(" ")
            return token.strip() if scheme.lower() == "bearer" else ""
    return None


class AuthInterceptor(grpc.ServerInterceptor):
    """Refuses calls without a valid token (UNAUTHENTICATED) or with a role too weak for the
    method (PERMISSION_DENIED) before any handler runs."""

    def __init__(self, tokens: TokenStore) -> None:
        self.tokens = tokens
        self.refusals = RateLimitedLog(log)

    def intercept_service(self, continuation: Callable, details: grpc.HandlerCallDetails):
        needed = required_role(details.method)
        if needed is None:
            return continuation(details)
        token = _bearer(details.invocation_metadata)
        if not token:
            return _refusal(continuation(details), grpc.StatusCode.UNAUTHENTICATED,
                            "missing `authorization: Bearer TOKEN` metadata")
        role = self.tokens.role_of(token)
        method = details.method[:120]
        if role is None:
            self.refusals.warning("refused %r: unknown token", method)
            return _refusal(continuation(details), grpc.StatusCode.UNAUTHENTICATED,
                            "the bearer token is not valid")
        if not allows(role, needed):
            self.refusals.warning("refused %r: role %s, needs %s", method, role, needed)
            return _refusal(continuation(details), grpc.StatusCode.PERMISSION_DENIED,
                            f"{details.method.rsplit('/', 1)[-1]} needs role {needed!r}; this "
                            f"token has role {role!r}")
        return _with_role(continuation(details), role)


class RateLimitedLog:
    """At most `burst` warnings per `window` seconds; the next one allowed says how many were
    suppressed (a client hammering bad tokens cannot flood the log)."""

    def __init__(self, logger: logging.Logger, burst: int = 10, window: float = 60.0) -> None:
        self.logger, self.burst, self.window = logger, burst, window
        self._lock = threading.Lock()
        self._start, self._count, self._suppressed = 0.0, 0, 0

    def warning(self, message: str, *args) -> None:
        with self._lock:
            now = time.monotonic()
            if now - self._start >= self.window:
                self._start, self._count = now, 0
            self._count += 1
            if self._count > self.burst:
                self._suppressed += 1
                return
            suppressed, self._suppressed = self._suppressed, 0
        if suppressed:
            message += f" ({suppressed} similar refusals not logged)"
        self.logger.warning(message, *args)


def _with_role(handler, role: str):
    """`handler` with CALLER_ROLE set to `role` while each of its behaviours runs."""
    if handler is None:
        return None

    def unary(behaviour):
        def run(request, context):
            CALLER_ROLE.set(role)
            return behaviour(request, context)
        return run

    def streaming(behaviour):
        def run(request, context):
            CALLER_ROLE.set(role)
            yield from behaviour(request, context)
        return run

    if handler.request_streaming and handler.response_streaming:
        return grpc.stream_stream_rpc_method_handler(
            streaming(handler.stream_stream), handler.request_deserializer,
            handler.response_serializer)
    if handler.request_streaming:
        return grpc.stream_unary_rpc_method_handler(
            unary(handler.stream_unary), handler.request_deserializer,
            handler.response_serializer)
    if handler.response_streaming:
        return grpc.unary_stream_rpc_method_handler(
            streaming(handler.unary_stream), handler.request_deserializer,
            handler.response_serializer)
    return grpc.unary_unary_rpc_method_handler(
        unary(handler.unary_unary), handler.request_deserializer, handler.response_serializer)


def _refusal(handler, code: grpc.StatusCode, message: str):
    """A handler of the same streaming shape as `handler` that aborts with `code`."""
    def abort(request, context):
        context.abort(code, message)

    def abort_stream(request, context):
        context.abort(code, message)
        yield  # pragma: no cover - abort raises

    if handler is None:
        return None
    if handler.request_streaming and handler.response_streaming:
        return grpc.stream_stream_rpc_method_handler(abort_stream)
    if handler.request_streaming:
        return grpc.stream_unary_rpc_method_handler(abort)
    if handler.response_streaming:
        return grpc.unary_stream_rpc_method_handler(abort_stream)
    return grpc.unary_unary_rpc_method_handler(abort)
