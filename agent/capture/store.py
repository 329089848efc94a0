"""Captures on disk: the frame (JPEG, or 16-bit TIFF for thermal, geotagged by
`agent.capture.frame_file`) beside its JSON sidecar (`agent.capture.sidecar`)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import msgspec

from agent.capture.frame_file import write_frame, write_original
from agent.capture.sidecar import nulls_for_non_finite
from agent.capture.sources import Frame
from agent.kb.facts import MissionSpec

MISSION_FILE = "mission.info"
"""Beside a mission's captures: its id, name, issue time and site conditions as JSON, so a
report built from the capture folders alone states them (not `*.json`: whatever reads every
`*.json` of the folder as a capture sidecar passes it by)."""


def mission_record(spec: MissionSpec) -> dict[str, Any]:
    """What MISSION_FILE holds for `spec`."""
    site = spec.site_conditions
    return {"mission_id": spec.mission_id, "fleet_id": spec.fleet_id, "name": spec.name,
            "issued_at": spec.issued_at,
            "conditions": None if site is None else msgspec.to_builtins(site)}


class CaptureStore:
    """`<root>/<mission_id>/<capture_id>.{jpg|tiff,json}` and the mission's MISSION_FILE;
    writes are blocking (use a thread)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._missions: dict[str, dict[str, Any]] = {}

    def know_mission(self, spec: MissionSpec) -> None:
        """Remember `spec` (no I/O): its MISSION_FILE is written with its first capture."""
        self._missions[spec.mission_id] = mission_record(spec)

    def save(self, mission_id: str, capture_id: str, frame: Frame, meta: dict[str, Any],
             original: Path | None = None) -> Path:
        """The frame (encoded and tagged from `meta`, or the camera's own `original` file
        kept as the camera wrote it: `agent.capture.frame_file.write_original`) and its
        sidecar."""
        folder = self.root / mission_id
        folder.mkdir(parents=True, exist_ok=True)
        record = self._missions.get(mission_id)
        if record is not None and not (folder / MISSION_FILE).exists():
            _write_json(folder / MISSION_FILE, record)
        meta = nulls_for_non_finite(meta)
        if original is None:
            path = write_frame(folder, capture_id, frame, {"mission_id": mission_id, **meta})
        else:
            path = write_original(folder, capture_id, original, frame.shape,
                                  {"mission_id": mission_id, **meta})
        _write_json(folder / f"{capture_id}.json", {"mission_id": mission_id, **meta,
                                                     "file": path.name})
        return path


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    """Whole or not at all (a reader never sees half a file)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True))
    os.replace(tmp, path)
