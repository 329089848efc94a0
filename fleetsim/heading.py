"""How well each pass held its heading, measured in the drones' flown tracks: every track
sample taken while a drone flew along a pass (the track's `work` column), against the
pass's planned heading. A pass is flown at constant row-aligned heading when its worst
sample is within a few degrees (`pass_heading_error_deg`: worst per pass flown;
`pass_heading_error_deg_max`: over all of them; `pass_heading_samples`: how many samples
that rests on; null without any)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from agent.kb.state import MissionState
from agent.pass_flight import heading_error_deg
from agent.track import read_pass_headings

DECIMALS = 2


def heading_keys(tracks: Iterable[Path], state: MissionState) -> dict[str, Any]:
    """The summary's heading keys from the track files of a coverage mission's drones."""
    worst: dict[str, float] = {}
    samples = 0
    for path in tracks:
        for pass_id, heading in read_pass_headings(path):
            planned = state.passes.get(pass_id)
            if planned is None:
                continue
            samples += 1
            error = heading_error_deg(heading, planned.heading_deg)
            worst[pass_id] = max(worst.get(pass_id, 0.0), error)
    return {
        "pass_heading_error_deg": {p: round(e, DECIMALS) for p, e in sorted(worst.items())},
        "pass_heading_error_deg_max": round(max(worst.values()), DECIMALS) if worst else None,
        "pass_heading_samples": samples,
    }
