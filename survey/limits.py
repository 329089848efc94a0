"""Bounds on plant and plan input, checked before and while parsing so that a hostile or
broken file costs a bounded amount of memory and time and is refused with a clear reason.

A 50 ha plant is about 2 000 tables and 0.5 MB of GeoJSON; the bounds leave room for the
largest plants (GW class, ~100 000 tables) while refusing what no plant layout looks like.
"""

from __future__ import annotations

MAX_FILE_BYTES = 64 * 1024 * 1024
"""Largest plant or plan file read (bytes), checked before reading it whole."""

MAX_NESTING_DEPTH = 32
"""Deepest JSON nesting (GeoJSON needs about 7) or XML element nesting (KML folders)."""

MAX_NUMBER_CHARS = 40
"""Longest number literal in JSON (a double needs at most 24 characters)."""

MAX_FEATURES = 200_000
"""Most features (tables, passes) in one file."""

MAX_VERTICES_PER_FEATURE = 20_000
"""Most positions in one feature's geometry, all rings and parts counted."""

MAX_VERTICES_TOTAL = 4_000_000
"""Most positions in one file."""

MAX_ID_CHARS = 64
"""Longest table or pass id: the fleet's limit for ids in its messages."""

MIN_TABLE_AREA_M2 = 0.25
"""Smallest table polygon: a quarter of a square metre is less than one module."""

MAX_TABLE_AREA_M2 = 2_000_000.0
"""Largest single polygon (200 ha): an array drawn as one polygon, but not a country."""

MAX_PLANT_EXTENT_M = 20_000.0
"""Largest distance between a plant's extreme corners; beyond it the local flat-ground
frame the planner works in would no longer be accurate to centimetres."""

MAX_CAPTURES = 2_000_000
"""Most captures one plan may hold (a 50 ha plant at 3 cm/px needs about 25 000)."""
