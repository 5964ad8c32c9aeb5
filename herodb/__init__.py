"""HeroDB: a persistent graph database for hierarchical traversable 3D scene graphs."""
from herodb.errors import HeroDBError
from herodb.model import SceneGraph
from herodb.store import Database, SceneInfo, open

__all__ = ["open", "Database", "SceneInfo", "SceneGraph", "HeroDBError"]
__version__ = "0.1.0"
