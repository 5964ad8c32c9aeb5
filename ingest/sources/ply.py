"""The vertex element of a PLY file, every property kept (Open3D drops the `ushort label` of
ScanNet's `*_vh_clean_2.labels.ply`). ASCII and binary (either byte order) files; in binary
files the vertex element must come before any element with list properties (faces), which is
how every writer we know lays them out."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from herodb.errors import InvalidArgument

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4",
          "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_ORDER = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": "="}


def _header(path: Path, data: bytes) -> tuple[str, list[tuple[str, int, list]], int]:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InvalidArgument("not a PLY file (no 'ply' magic or no end_header)", path=str(path),
                              field="header")
    body = data.index(b"\n", end) + 1
    fmt, elements = None, []
    for line in data[:end].decode("ascii", "replace").splitlines()[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "element":
            elements.append((parts[1], int(parts[2]), []))
        elif parts[0] == "property" and elements:
            elements[-1][2].append(parts[1:])
    if fmt not in _ORDER:
        raise InvalidArgument(f"unsupported PLY format {fmt!r}", path=str(path), field="format")
    return fmt, elements, body


def vertex_properties(path: Path) -> list[str]:
    """Names of the vertex properties, from the header alone ([] if not a readable PLY)."""
    with path.open("rb") as f:
        head = f.read(65536)
    try:
        _, elements, _ = _header(path, head)
    except (InvalidArgument, ValueError):
        return []
    return [p[-1] for name, _, props in elements if name == "vertex" for p in props]


def read_ply_vertices(path: Path) -> dict[str, np.ndarray]:
    """Property name -> array (one value per vertex) of the PLY's `vertex` element."""
    if not path.is_file():
        raise InvalidArgument("file is missing", path=str(path))
    data = path.read_bytes()
    fmt, elements, body = _header(path, data)
    offset, skip_lines = body, 0
    for name, count, props in elements:
        if any(p[0] == "list" for p in props) and name != "vertex":
            raise InvalidArgument(f"element {name!r} with list properties precedes the vertices",
                                  path=str(path), field=name)
        if name != "vertex" and not props:
            continue
        try:
            dtype = np.dtype([(p[1], _ORDER[fmt] + _TYPES[p[0]]) for p in props])
        except (KeyError, IndexError):
            raise InvalidArgument(f"unsupported property types in element {name!r}: {props}",
                                  path=str(path), field=name) from None
        if name == "vertex":
            try:
                if fmt == "ascii":
                    lines = data[body:].decode("ascii").splitlines()[skip_lines:skip_lines + count]
                    table = np.loadtxt(lines, dtype=dtype, ndmin=1)
                else:
                    table = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
            except ValueError as e:
                raise InvalidArgument(f"truncated or malformed vertex data: {e}", path=str(path),
                                      field="vertex") from None
            if len(table) != count:
                raise InvalidArgument(f"header says {count} vertices, file holds {len(table)}",
                                      path=str(path), field="vertex")
            return {p[1]: table[p[1]] for p in props}
        offset += dtype.itemsize * count
        skip_lines += count
    raise InvalidArgument("no vertex element", path=str(path), field="vertex")
