"""The per-drone companion agent: what runs on the drone (the `pvswarm agent` service)."""
