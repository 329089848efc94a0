"""SwarmLink: register/forward inter-agent messaging over Zenoh."""
