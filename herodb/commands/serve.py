"""herodb serve: run the gRPC server over a database directory."""
from __future__ import annotations

from herodb.commands._common import add_db_argument, database_path
from herodb.service.server import DEFAULT_MAX_MESSAGE_BYTES, ServerConfig, serve

NAME = "serve"
HELP = "serve a database over gRPC (herodb.v1, health, reflection) until SIGTERM/SIGINT"


def add_arguments(parser) -> None:
    add_db_argument(parser)
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default: "
                        "loopback only)")
    parser.add_argument("--port", type=int, default=50051, help="port (0: pick a free one)")
    parser.add_argument("--token-file", metavar="F", help="file of `TOKEN ROLE` lines (roles "
                        "read, write, admin); without it calls are not authenticated")
    parser.add_argument("--tls-cert", metavar="C", help="server certificate chain (PEM)")
    parser.add_argument("--tls-key", metavar="K", help="server private key (PEM)")
    parser.add_argument("--tls-client-ca", metavar="CA", help="require client certificates "
                        "signed by this CA (mTLS)")
    parser.add_argument("--max-message-bytes", type=int, default=DEFAULT_MAX_MESSAGE_BYTES,
                        metavar="N", help="largest request or response message")
    parser.add_argument("--workers", type=int, default=16, help="RPC worker threads")
    parser.add_argument("--config", metavar="FILE", help="operator settings (TOML): ingest "
                        "defaults, named VLM verifier endpoints, embedders clients may pick")
    parser.add_argument("--ingest-root", metavar="DIR", help="StartIngest reads server-side "
                        "sources only under this directory (without it: none)")
    parser.add_argument("--grace", type=float, default=10.0,
                        help="seconds to let calls and the running ingest job finish on "
                             "shutdown")


def run(args) -> int:
    return serve(ServerConfig(db=database_path(args), host=args.host, port=args.port,
                              token_file=args.token_file, tls_cert=args.tls_cert,
                              tls_key=args.tls_key, tls_client_ca=args.tls_client_ca,
                              max_message_bytes=args.max_message_bytes, workers=args.workers,
                              config=args.config, ingest_root=args.ingest_root),
                 grace=args.grace)
