"""The committed gRPC modules are what `python -m herodb.service.codegen` makes from the
proto today: a proto edited without regenerating fails here."""
from __future__ import annotations

from herodb.service.codegen import DEFAULT_OUT, PROTOS, generate


def test_generated_code_is_fresh(tmp_path):
    assert [p.name for p in PROTOS] == ["herodb.proto"]
    fresh = generate(tmp_path)
    assert {p.name for p in fresh} == {"__init__.py", "herodb_pb2.py", "herodb_pb2.pyi",
                                      "herodb_pb2_grpc.py"}
    for path in fresh:
        committed = DEFAULT_OUT / path.name
        assert committed.is_file(), f"{committed} is missing: run python -m herodb.service.codegen"
        assert committed.read_text() == path.read_text(), (
            f"{committed} is stale: run python -m herodb.service.codegen")


def test_generated_imports_use_the_client_package(tmp_path):
    grpc_module = next(p for p in generate(tmp_path) if p.name == "herodb_pb2_grpc.py")
    text = grpc_module.read_text()
    assert "from herodb_client.pb import herodb_pb2" in text
    assert "from herodb.v1" not in text


def test_every_field_and_message_is_commented():
    text = PROTOS[0].read_text().splitlines()
    for i, line in enumerate(text):
        body = line.strip()
        is_field = body.endswith(";") and "=" in body and not body.startswith(
            ("//", "syntax", "package", "option"))
        is_decl = body.startswith(("message ", "enum ", "rpc ", "service "))
        if is_field or is_decl:
            assert text[i - 1].strip().startswith("//"), f"line {i + 1} has no comment: {body}"
    enums = [l.split()[1] for l in text if l.startswith("enum ")]
    for name in enums:
        start = text.index(f"enum {name} {{")
        first = next(l for l in text[start + 1:] if "=" in l)
        assert first.strip().endswith("_UNSPECIFIED = 0;"), name
