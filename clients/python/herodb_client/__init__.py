"""Python client of the HeroDB gRPC service (herodb.v1).

    from herodb_client import Client
    with Client("127.0.0.1:50051", token="...") as c:
        hits = c.search("house", "kitchen", mode="text")
        path = c.plan_path("house", (0.5, 1.5, 0), "the bed in the bedroom")
"""
from herodb_client.client import Client, HeroDBClientError
from herodb_client.frames import frame_message
from herodb_client.types import (DeleteResult, Edge, EmbeddingSpace, GroundResult, Interaction,
                                 Job, JobEvent, Node, ObjectHit, PathResult, RoomHit,
                                 SceneInfo, SceneVersion, SearchHit, StageProgress,
                                 SubgraphChunk)

__all__ = ["Client", "HeroDBClientError", "frame_message", "DeleteResult", "Edge",
           "EmbeddingSpace", "GroundResult", "Interaction", "Job", "JobEvent", "Node",
           "ObjectHit", "PathResult", "RoomHit", "SceneInfo", "SceneVersion", "SearchHit",
           "StageProgress", "SubgraphChunk"]
