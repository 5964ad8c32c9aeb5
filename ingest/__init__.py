"""HeroDB ingest worker: sources -> fusion -> floors -> rooms -> objects -> navigation -> commit."""
