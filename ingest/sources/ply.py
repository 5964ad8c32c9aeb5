"""The vertex element of a PLY file, every property kept (Open3D drops the `ushort label` of
ScanNet's `*_vh_clean_2.labels.ply`), read with plyfile (ASCII and binary of either byte
order)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyHeaderParseError, PlyParseError

from herodb.errors import InvalidArgument


def _read(path: Path) -> PlyData:
    try:
        return PlyData.read(str(path))
    except PlyHeaderParseError as exc:
        raise InvalidArgument(f"not a readable PLY header: {exc}", path=str(path),
                              field="header") from None
    except (PlyParseError, ValueError, EOFError) as exc:
        raise InvalidArgument(f"truncated or malformed PLY data: {exc}", path=str(path),
                              field="vertex") from None


def vertex_properties(path: Path) -> list[str]:
    """Names of the vertex properties ([] if not a readable PLY)."""
    try:
        ply = _read(path)
    except InvalidArgument:
        return []
    return [p.name for p in ply["vertex"].properties] if "vertex" in ply else []


def read_ply_vertices(path: Path) -> dict[str, np.ndarray]:
    """Property name -> array (one value per vertex) of the PLY's `vertex` element."""
    if not path.is_file():
        raise InvalidArgument("file is missing", path=str(path))
    ply = _read(path)
    if "vertex" not in ply:
        raise InvalidArgument("no vertex element", path=str(path), field="vertex")
    data = ply["vertex"].data
    return {name: np.asarray(data[name]) for name in data.dtype.names}
