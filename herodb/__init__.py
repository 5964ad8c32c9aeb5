"""HeroDB: a persistent graph database for hierarchical traversable 3D scene graphs.

`herodb.connect(target)` opens a database directory or a server behind one API;
`herodb.open(path)` is the embedded database itself (`Database`, `Scene`)."""
from importlib.metadata import PackageNotFoundError, version

from herodb.connection import (Connection, EmbeddedConnection, RemoteConnection, SceneHandle,
                               connect)
from herodb.errors import DatabaseLocked, HeroDBError
from herodb.model import SceneGraph
from herodb.scene import Scene
from herodb.store import Database, SceneInfo, open
from herodb_client.types import (DeleteResult, GroundResult, Interaction, ObjectHit, PathResult,
                                 RoomHit, SearchHit)

try:
    __version__ = version("herodb")
except PackageNotFoundError:       # a source tree on sys.path, not installed
    __version__ = "0.1.0"

__all__ = ["connect", "open", "Connection", "EmbeddedConnection", "RemoteConnection",
           "SceneHandle", "Database", "Scene", "SceneInfo", "SceneGraph", "HeroDBError",
           "DatabaseLocked", "SearchHit", "GroundResult", "RoomHit", "ObjectHit", "PathResult",
           "Interaction", "DeleteResult", "__version__"]
