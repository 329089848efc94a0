"""Captures on disk: the frame (JPEG, or 16-bit TIFF for thermal, geotagged by
`agent.capture.frame_file`) beside its JSON sidecar (`agent.capture.sidecar`)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from agent.capture.frame_file import write_frame
from agent.capture.sidecar import nulls_for_non_finite
from agent.capture.sources import Frame


class CaptureStore:
    """`<root>/<mission_id>/<capture_id>.{jpg|tiff,json}`; writes are blocking (use a thread)."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def save(self, mission_id: str, capture_id: str, frame: Frame, meta: dict[str, Any]) -> Path:
        folder = self.root / mission_id
        folder.mkdir(parents=True, exist_ok=True)
        meta = nulls_for_non_finite(meta)
        path = write_frame(folder, capture_id, frame, {"mission_id": mission_id, **meta})
        tmp = folder / f".{capture_id}.json.tmp"
        tmp.write_text(json.dumps({"mission_id": mission_id, **meta, "file": path.name},
                                  indent=1, sort_keys=True))
        os.replace(tmp, folder / f"{capture_id}.json")
        return path
