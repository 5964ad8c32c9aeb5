"""`herodb` command line: ingest scenes, query them (search, ground, path, HQL, SQL, an
interactive shell) embedded or through a server, serve them, export and import them.

Each subcommand lives in `herodb/commands/<name>.py` and defines NAME, HELP,
add_arguments(parser) and run(args) -> int; this module only discovers and dispatches them,
and renders project errors as one readable line."""
from __future__ import annotations

import argparse
import importlib
import logging
import os
import pkgutil
import re
import sys

import herodb
from herodb import commands
from herodb.errors import HeroDBError


class Parser(argparse.ArgumentParser):
    """Arguments that start with a minus and a digit are values, not options: `--from
    -1.5,2,0`, `--vector -0.3,0.1` (no HeroDB option looks like a number)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d[\d.,eE+-]*$")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="herodb", description=__doc__.split("\n\n")[0],
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"herodb {herodb.__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for mod in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"herodb.commands.{mod.name}")
        if not hasattr(module, "NAME"):
            continue
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    # model loading bars would interleave with the command's own output
    os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")
    os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args._run(args) or 0)
    except HeroDBError as exc:
        print(f"herodb {args.command}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
