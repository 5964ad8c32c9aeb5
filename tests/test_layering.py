"""The allowed import directions between the layers, read from the source (every `import`
and `from ... import`, top level or inside functions):

    planner          pure algorithms: no herodb, no ingest, no service
    herodb core      (store, schema, vectors, query, scene, ...): no service, no CLI; `ingest`
                     only inside functions (Database.ingest, lazily), never at import time
    ingest           herodb core and planner; no service, no CLI
    herodb.service   anything but the CLI
    herodb.commands  anything (the CLI is the top)
    herodb_client    nothing of the server: it installs on its own
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
APPS = ("herodb.service", "herodb.commands", "herodb.cli")
SERVER_SIDE = ("herodb", "ingest", "planner")


def layer(module: str) -> str:
    if module.startswith(APPS):
        return "cli" if module.startswith(("herodb.commands", "herodb.cli")) else "service"
    return module.split(".")[0]        # herodb (core), ingest, planner, herodb_client


def imports(path: Path) -> list[tuple[str, bool, int]]:
    """(imported module, at module import time?, line) of every import in the file."""
    tree = ast.parse(path.read_text(), str(path))
    out = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                   ast.Lambda))
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue                                    # annotations only
            if isinstance(child, ast.Import):
                out.extend((a.name, top, child.lineno) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                out.append((child.module, top, child.lineno))
            visit(child, inner)

    visit(tree, True)
    return out


def module_of(path: Path, base: Path) -> str:
    parts = list(path.relative_to(base).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def sources() -> list[tuple[str, Path]]:
    files = [(module_of(p, ROOT), p) for top in SERVER_SIDE for p in (ROOT / top).rglob("*.py")]
    client = ROOT / "clients" / "python"
    files += [(module_of(p, client), p) for p in (client / "herodb_client").rglob("*.py")]
    return sorted(files)


def violation(src: str, target: str, top: bool) -> str | None:
    a, b = layer(src), layer(target)
    if b not in ("herodb", "ingest", "planner", "service", "cli", "herodb_client") or a == b:
        return None
    if a == "planner":
        return "planner is pure algorithms"
    if a == "herodb_client":
        return "the client installs without the server"
    if b == "cli" and a != "cli":
        return "only the CLI imports the CLI"
    if b == "service" and a in ("herodb", "ingest"):
        return "core and ingest never import the service"
    if a == "herodb" and b == "ingest" and top:
        return "core imports ingest only lazily, inside functions"
    return None


@pytest.mark.parametrize("module,path", sources(), ids=[m for m, _ in sources()])
def test_imports_follow_the_layers(module, path):
    bad = [f"{path.relative_to(ROOT)}:{line}: {module} imports {target}: {why}"
           for target, top, line in imports(path)
           if (why := violation(module, target, top))]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_violations():
    assert violation("planner.paths", "herodb.store", False)
    assert violation("herodb.store", "ingest.api", True)
    assert not violation("herodb.store", "ingest.api", False)
    assert violation("herodb.scene", "herodb.service.convert", False)
    assert violation("ingest.pipeline", "herodb.commands.ingest", False)
    assert violation("herodb_client.client", "herodb.errors", False)
    assert not violation("herodb.commands.shell", "herodb.service.server", True)
