"""herodb shell: an interactive prompt for HQL and SQL, as the DuckDB and Kuzu shells have.

A statement may span lines and ends with `;`. SQL is recognised by its first keyword (SELECT,
FROM, VALUES, DESCRIBE, SHOW, SUMMARIZE, `WITH name AS (`, or EXPLAIN before one of them);
everything else is HQL. Dot commands: .mode table|json|csv, .scenes, .help, .quit. On a terminal lines are
edited with readline and kept in a history file; piped input runs as a script."""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from herodb.commands._common import add_backend_arguments, open_connection
from herodb.errors import HeroDBError
from herodb.output import FORMATS, render

NAME = "shell"
HELP = "interactive HQL and SQL prompt (--db or --server); reads a script from a pipe"
SQL_FIRST_WORDS = ("SELECT", "FROM", "VALUES", "DESCRIBE", "SHOW", "SUMMARIZE")
SQL_CTE = re.compile(r"WITH\s+(RECURSIVE\s+)?\w+\s+AS\s*\(", re.IGNORECASE)   # HQL has WITH too
HISTORY_ENV = "HERODB_HISTORY"
HELP_TEXT = """\
Statements end with ';' and may span lines. SQL: SELECT/WITH/... (read-only, over the scene
tables); anything else is HQL (USE SCENE s MATCH ... RETURN ..., CALL ..., EXPLAIN ...).
  .mode table|json|csv   output format
  .scenes                list the scenes
  .help                  this text
  .quit                  leave (also Ctrl-D)"""


def add_arguments(parser) -> None:
    add_backend_arguments(parser)


def is_sql(statement: str) -> bool:
    text = statement.strip()
    if text[:7].upper() == "EXPLAIN":
        text = text[7:].strip()
    words = text.split(None, 1)
    return bool(words) and (words[0].upper() in SQL_FIRST_WORDS or bool(SQL_CTE.match(text)))


class Shell:
    def __init__(self, conn, mode: str) -> None:
        self.conn, self.mode = conn, mode
        self.failures, self.buffer = 0, []     # buffer: lines of the unfinished statement

    def run_statement(self, statement: str) -> None:
        try:
            result = (self.conn.sql(statement) if is_sql(statement)
                      else self.conn.query(statement))
            print(render(result, self.mode), flush=True)
        except HeroDBError as exc:
            self.failures += 1
            print(f"Error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)

    def run_dot(self, line: str) -> bool:
        """Run a dot command; False means quit."""
        word, _, rest = line.partition(" ")
        if word in (".quit", ".exit"):
            return False
        if word == ".help":
            print(HELP_TEXT)
        elif word == ".mode":
            if rest.strip() not in FORMATS:
                self.failures += 1
                print(f"Error: .mode takes one of {', '.join(FORMATS)}", file=sys.stderr)
            else:
                self.mode = rest.strip()
        elif word == ".scenes":
            print(render([{"name": s.name, "current_version": s.current_version,
                           "versions": [v.version for v in s.versions], **s.counts}
                          for s in self.conn.scenes()], self.mode), flush=True)
        else:
            self.failures += 1
            print(f"Error: unknown command {word} (.help lists them)", file=sys.stderr)
        return True

    def loop(self, lines) -> None:
        """Run the lines' statements and dot commands; a None line drops the unfinished
        statement (Ctrl-C at the prompt)."""
        self.buffer = []
        for line in lines:
            if line is None:
                self.buffer = []
            elif not self.buffer and line.strip().startswith("."):
                if not self.run_dot(line.strip()):
                    return
            elif self.buffer or line.strip():
                self.buffer.append(line)
                if line.rstrip().endswith(";"):
                    statement, self.buffer = "\n".join(self.buffer), []
                    self.run_statement(statement.rstrip().rstrip(";"))
        if "".join(self.buffer).strip():      # a last statement without its ';'
            self.run_statement("\n".join(self.buffer))

    def prompt(self) -> str:
        return "   ...> " if self.buffer else "herodb> "


def _terminal_lines(prompt_of):
    import readline

    history = Path(os.environ.get(HISTORY_ENV) or Path.home() / ".herodb_history")
    try:
        readline.read_history_file(history)
    except OSError:
        pass
    try:
        while True:
            try:
                yield input(prompt_of())
            except EOFError:
                print()
                return
            except KeyboardInterrupt:          # drop the statement being typed
                print("^C")
                yield None
    finally:
        try:
            readline.write_history_file(history)
        except OSError:
            pass


def run(args) -> int:
    interactive = sys.stdin.isatty()
    with open_connection(args) as conn:
        shell = Shell(conn, args.format)
        if interactive:
            print(f"herodb shell on {conn}; .help for help, .quit to leave")
            shell.loop(_terminal_lines(shell.prompt))
            return 0
        shell.loop(line.rstrip("\n") for line in sys.stdin)
    return 1 if shell.failures else 0
