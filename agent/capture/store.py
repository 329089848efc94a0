"""Captures on disk: the frame (PNG, or 16-bit TIFF for thermal) beside a JSON of its metadata."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from agent.capture.sources import Frame


class CaptureStore:
    """`<root>/<mission_id>/<capture_id>.{png|tiff,json}`; writes are blocking (use a thread)."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def save(self, mission_id: str, capture_id: str, frame: Frame, meta: dict[str, Any]) -> Path:
        import cv2

        folder = self.root / mission_id
        folder.mkdir(parents=True, exist_ok=True)
        if frame.ndim == 3:
            image: np.ndarray[Any, Any] = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
            path = folder / f"{capture_id}.png"
        else:
            image = frame
            path = folder / f"{capture_id}.{'tiff' if frame.dtype == np.uint16 else 'png'}"
        if not cv2.imwrite(str(path), image):
            raise OSError(f"could not write {path}")
        tmp = folder / f".{capture_id}.json.tmp"
        tmp.write_text(json.dumps({**meta, "file": path.name}, indent=1, sort_keys=True))
        os.replace(tmp, folder / f"{capture_id}.json")
        return path
