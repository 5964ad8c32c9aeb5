"""The gRPC service (herodb.v1): server, servicer, auth, jobs; see `herodb.service.server`."""
