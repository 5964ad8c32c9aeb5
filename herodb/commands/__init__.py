"""CLI subcommands, one module each (see herodb/cli.py)."""
