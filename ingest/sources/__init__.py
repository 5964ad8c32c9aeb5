"""Scene sources: readers of real captures and procedural houses, behind one `open_source`."""
from __future__ import annotations

import inspect
from pathlib import Path
from typing import Callable

from herodb.errors import InvalidArgument

from .base import Frame, NavGraphData, PointCloud, SkippedFrame, Source

# format name -> (detector(path) -> bool, opener(path, **options) -> Source); filled by
# `register` in each reader module, imported below.
_READERS: dict[str, tuple[Callable[[Path], bool], Callable[..., Source]]] = {}


def register(name: str, detect: Callable[[Path], bool], opener: Callable[..., Source]) -> None:
    _READERS[name] = (detect, opener)


def formats() -> list[str]:
    _load_readers()
    return sorted(_READERS)


def open_source(path: str | Path, format: str | None = None, **options) -> Source:
    """Open a capture, point cloud or graph at `path`; `format` names a reader, or the layout
    decides."""
    _load_readers()
    p = Path(path)
    if format is not None:
        if format not in _READERS:
            raise InvalidArgument(f"unknown source format {format!r}; known: {', '.join(formats())}",
                                  field="format")
        return _open(format, p, options)
    if not p.exists() and not str(path).startswith("synthetic:"):
        raise InvalidArgument("no such file or directory", path=str(p))
    for name, (detect, _) in _READERS.items():
        if detect(p):
            return _open(name, p, options)
    raise InvalidArgument(f"cannot tell the layout of this source; pass format= one of "
                          f"{', '.join(formats())}", path=str(p))


def _open(name: str, path: Path, options: dict) -> Source:
    """Call the reader's opener, turning an option it does not take into InvalidArgument."""
    opener = _READERS[name][1]
    try:
        inspect.signature(opener).bind(path, **options)
    except TypeError as e:
        raise InvalidArgument(f"format {name}: {e}", field="options") from None
    return opener(path, **options)


def _load_readers() -> None:
    """Import the reader modules (each registers itself)."""
    import importlib
    import pkgutil

    for mod in pkgutil.iter_modules(__path__):
        if mod.name not in ("base",):
            importlib.import_module(f"{__name__}.{mod.name}")


__all__ = ["Frame", "PointCloud", "NavGraphData", "SkippedFrame", "Source", "open_source",
           "register", "formats"]
