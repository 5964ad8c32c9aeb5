"""The HeroDB gRPC server: the herodb.v1 servicer plus standard health checking and
reflection, bearer-token roles, TLS/mTLS, message size limits and graceful shutdown.

    server = start(ServerConfig(db="DIR", port=0))   # port 0: pick a free one
    ... server.port ...
    server.stop(grace=5.0)
"""
from __future__ import annotations

import gc
import logging
import signal
import threading
from concurrent import futures
from dataclasses import dataclass
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

import herodb
from herodb.errors import InvalidArgument
from herodb.service.auth import AuthInterceptor, TokenStore
from herodb.service.jobs import JobQueue, JobStore
from herodb.service.servicer import HeroDBServicer
from herodb.service.settings import ServiceSettings
from herodb_client.pb import herodb_pb2 as pb
from herodb_client.pb import herodb_pb2_grpc as pb_grpc

log = logging.getLogger(__name__)

SERVICE_NAME = pb.DESCRIPTOR.services_by_name["HeroDB"].full_name
DEFAULT_MAX_MESSAGE_BYTES = 64 << 20


@dataclass
class ServerConfig:
    db: str | Path
    host: str = "127.0.0.1"
    port: int = 50051
    token_file: str | Path | None = None
    tls_cert: str | Path | None = None
    tls_key: str | Path | None = None
    tls_client_ca: str | Path | None = None      # require client certificates signed by it
    max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES
    workers: int = 16
    config: str | Path | None = None             # operator settings (service/settings.py)
    ingest_root: str | Path | None = None        # StartIngest reads server paths only here


class Server:
    """A started server; `port` is the bound port."""

    def __init__(self, config: ServerConfig) -> None:
        self.config = config
        _check(config)
        creds = _credentials(config)
        interceptors = []
        if config.token_file is not None:
            interceptors.append(AuthInterceptor(TokenStore.load(config.token_file)))
        elif config.host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("serving on %s without a token file: anyone who can reach the port "
                        "may read, ingest and delete", config.host)
        settings = ServiceSettings.load(config.config)
        ingest_root = _ingest_root(config.ingest_root)
        self.db = herodb.open(config.db)
        self.jobs = JobQueue(JobStore(self.db))
        size = int(config.max_message_bytes)
        # grpc.aio (handlers on its event loop, no hand-off to a pool thread) was measured
        # against this on a unary echo (2026-12-17, 2 cores): no faster at 1 client (p50
        # 0.68-0.76 vs 0.65-0.71 ms, 7-15% more server CPU a call), so the pool stays
        self._grpc = grpc.server(
            futures.ThreadPoolExecutor(max_workers=config.workers,
                                       thread_name_prefix="herodb-rpc"),
            interceptors=interceptors,
            options=[("grpc.max_receive_message_length", size),
                     ("grpc.max_send_message_length", size),
                     ("grpc.so_reuseport", 0)])   # a second server on the port must fail
        self.servicer = HeroDBServicer(self.db, self.jobs, max_message_bytes=size,
                                       settings=settings, ingest_root=ingest_root)
        pb_grpc.add_HeroDBServicer_to_server(self.servicer, self._grpc)
        self.health = health.HealthServicer()
        self._set_health(health_pb2.HealthCheckResponse.NOT_SERVING)   # until models load
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self._grpc)
        reflection.enable_server_reflection(
            (SERVICE_NAME, health_pb2.DESCRIPTOR.services_by_name["Health"].full_name,
             reflection.SERVICE_NAME), self._grpc)
        address = f"{_bracket(config.host)}:{config.port}"
        try:
            self.port = (self._grpc.add_secure_port(address, creds) if creds
                         else self._grpc.add_insecure_port(address))
        except RuntimeError as exc:
            self.jobs.shutdown(0)
            self.db.close()
            raise InvalidArgument(f"cannot bind {address}: {exc}", field="port") from None
        self._grpc.start()
        _load_embedders(self.db)
        _freeze_heap()
        self._set_health(health_pb2.HealthCheckResponse.SERVING)
        self._stopped = threading.Event()
        log.info("HeroDB serving %s on %s:%d (%s, %s)", config.db, config.host, self.port,
                 "TLS" if creds else "plaintext",
                 "tokens" if config.token_file else "no authentication")

    def _set_health(self, status: int) -> None:
        for name in ("", SERVICE_NAME):
            self.health.set(name, status)

    def stop(self, grace: float = 10.0) -> None:
        """Stop accepting calls, let running calls finish for `grace` seconds, let the running
        ingest job finish in that time or abandon it (nothing half-written is committed)."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        self.servicer.stopping.set()          # change feeds end their streams
        self.health.enter_graceful_shutdown()
        done = self._grpc.stop(grace)
        self.jobs.shutdown(grace)
        done.wait(grace + 1)
        self.db.close()
        gc.unfreeze()      # collectable again at exit (native extensions warn of leaks)
        log.info("HeroDB server stopped")

    def wait(self) -> None:
        self._stopped.wait()


def start(config: ServerConfig) -> Server:
    return Server(config)


def serve(config: ServerConfig, grace: float = 10.0) -> int:
    """Run until SIGTERM or SIGINT, then shut down gracefully. While it runs, the database
    directory names the server (`server.json`), so a locked database can say where to ask."""
    from herodb.dbdir import remove_server_file, write_server_file

    server = start(config)
    address = f"{_bracket(config.host)}:{server.port}"
    write_server_file(config.db, address, tls=config.tls_cert is not None)
    print(f"herodb serving on {address}", flush=True)
    stop = threading.Event()

    def on_signal(signum, frame):
        log.warning("received %s: shutting down", signal.Signals(signum).name)
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)
    try:
        # a timed wait: an untimed one missed a SIGTERM for good while a thread imported
        # torch; a signal taken by another thread only flags the handler, which the main
        # thread runs when it next wakes
        while not stop.wait(0.25):
            pass
        server.stop(grace)
    finally:
        remove_server_file(config.db)
    return 0


def _load_embedders(db: herodb.Database) -> None:
    """Load the embedder of every stored space now: loading one on the first Search holds the
    GIL for seconds and stalls every RPC. One that cannot load is warned about; Search and
    Ground in its space then fail with the loader's error, as they would without this."""
    from herodb.embed import load_embedder

    if not (db.path / "vectors").exists():    # no spaces: not even worth importing LanceDB
        return
    for model_id in db.vectors.dims():
        try:
            load_embedder(model_id)
        except Exception as exc:   # any loader failure must leave the server serving
            log.warning("embedding space %r: its embedder is not available (%s); Search and "
                        "Ground in it will fail", model_id, exc)


def _freeze_heap() -> None:
    """Move what start-up built (modules, models: millions of objects) out of the garbage
    collector's reach: a full collection would walk all of it again, holding the GIL for
    hundreds of milliseconds while every call waits. Start-up's own garbage is collected
    first, so nothing unreachable is frozen."""
    gc.collect()
    gc.freeze()


def _check(c: ServerConfig) -> None:
    if (c.tls_cert is None) != (c.tls_key is None):
        raise InvalidArgument("--tls-cert and --tls-key go together", field="tls_key")
    if c.tls_client_ca is not None and c.tls_cert is None:
        raise InvalidArgument("client certificates (--tls-client-ca) need server TLS "
                              "(--tls-cert and --tls-key)", field="tls_client_ca")
    if not 1024 <= int(c.max_message_bytes) <= 2**31 - 1:
        raise InvalidArgument("max message bytes must be between 1024 and 2^31 - 1",
                              field="max_message_bytes")


def _ingest_root(root: str | Path | None) -> Path | None:
    if root is None:
        return None
    p = Path(root)
    if not p.is_dir():
        raise InvalidArgument("the ingest root must be an existing directory", path=str(p),
                              field="ingest_root")
    return p.resolve()


def _read(path: str | Path, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise InvalidArgument(f"cannot read the {what}: {exc.strerror}", path=str(path)) from None


def _credentials(c: ServerConfig) -> grpc.ServerCredentials | None:
    if c.tls_cert is None:
        return None
    pair = [(_read(c.tls_key, "TLS key"), _read(c.tls_cert, "TLS certificate"))]
    if c.tls_client_ca is None:
        return grpc.ssl_server_credentials(pair)
    return grpc.ssl_server_credentials(pair, root_certificates=_read(c.tls_client_ca,
                                                                      "client CA"),
                                       require_client_auth=True)


def _bracket(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host
