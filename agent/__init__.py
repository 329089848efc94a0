"""The per-drone companion agent: composition root, CLI and fleet simulation."""
