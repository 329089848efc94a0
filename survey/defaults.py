"""The planner's defaults, in a module light enough for the command line's parser to read
without loading the geometry libraries."""

from __future__ import annotations

DEFAULT_FRONT_OVERLAP = 0.8
DEFAULT_SIDE_OVERLAP = 0.6
DEFAULT_CEILING_M = 120.0
"""Usual legal ceiling for drones (EU open category, US Part 107), above ground."""
DEFAULT_MIN_ALTITUDE_M = 10.0
"""Lowest altitude planned: clear of tables, fences and lighting masts with margin."""
DEFAULT_MAX_GAP_M = 5.0
"""Gaps between tables along a line up to this are flown over (the gaps between tables of
a row are 0.5-3 m); longer ones (roads, 6 m and more with their verges) cut the line."""
DEFAULT_MIN_CAPTURE_INTERVAL_S = 1.0
"""Fastest capture rhythm planned: a frame per second is what MAVLink-triggered cameras and
onboard scoring keep up with."""
EXAMPLE_PLANTS = ("fixed-tilt", "tracker", "large")
"""The synthetic plants of `survey.synth`."""
