"""Captures: camera sources, on-disk storage with metadata, and scoring off the event loop."""
