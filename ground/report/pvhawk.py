"""The thermal frames laid out as PV-Hawk takes them, one work folder per drone (PV-Hawk
follows one camera along one trajectory, like a video):
`<drone>/splitted/radiometric/frame_%06d.tiff` (single-channel uint16 at native resolution,
the raw radiometric values), `<drone>/splitted/gps/gps.json` (a list of [lon, lat, alt],
one per frame) and `<drone>/splitted/timestamps.csv` (one ISO 8601 time per line), frames
numbered from 0 in capture order. TIFF captures are copied byte for byte; other 16-bit
frames are written as TIFF with their metadata."""

from __future__ import annotations

import json
import shutil
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from agent.capture.frame_file import encode_frame
from ground.report.captures import Capture, Problem

FRAME_NAME = "frame_{:06d}.tiff"
TIFF_SUFFIXES = (".tif", ".tiff")


def pvhawk_time(at: float) -> str:
    """PV-Hawk's timestamp form: ISO 8601 with microseconds, no zone (times are UTC)."""
    return datetime.fromtimestamp(at, UTC).replace(tzinfo=None).isoformat(
        timespec="microseconds")


def _radiometric(path: Path) -> np.ndarray | None:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint16 or image.ndim != 2:
        return None
    return np.asarray(image)


def write_pvhawk(folder: Path, by_drone: dict[str, list[Capture]]) -> tuple[int, list[Problem]]:
    """Write each drone's accepted thermal frames; returns (frames written, problems)."""
    written = 0
    problems: list[Problem] = []
    for drone_id, captures in sorted(by_drone.items()):
        frames: list[tuple[Capture, Path]] = [
            (c, c.frame_path) for c in captures if c.frame_path is not None]
        if not frames:
            continue
        root = folder / drone_id / "splitted"
        (root / "radiometric").mkdir(parents=True, exist_ok=True)
        (root / "gps").mkdir(exist_ok=True)
        gps: list[list[float]] = []
        times: list[str] = []
        for capture, source in frames:
            pixels = _radiometric(source)
            if pixels is None:
                problems.append(Problem(capture.sidecar.file, "not a single-channel 16-bit "
                                        "frame: left out of the PV-Hawk export"))
                continue
            target = root / "radiometric" / FRAME_NAME.format(len(gps))
            if source.suffix.lower() in TIFF_SUFFIXES:
                shutil.copyfile(source, target)
            else:
                target.write_bytes(encode_frame(pixels, capture.sidecar).data)
            s = capture.sidecar
            gps.append([s.lon, s.lat, s.gps_altitude_m])
            times.append(pvhawk_time(s.at))
        (root / "gps" / "gps.json").write_text(json.dumps(gps))
        (root / "timestamps.csv").write_text("".join(f"{t}\n" for t in times))
        written += len(gps)
    return written, problems

