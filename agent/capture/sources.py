"""Where frames come from: a simulated camera, a folder a camera tool writes to, or OpenCV.

Every source is asked for one frame per waypoint with `grab(shot)`; blocking work
(rendering, reading files, talking to a device) runs in the executor it is given,
never on the event loop.
"""

from __future__ import annotations

import asyncio
import json
import time
import zlib
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import structlog
from numpy.typing import NDArray

from quality import Kind
from quality.synth import Defects, Glare, render

log = structlog.get_logger(__name__)
Frame = NDArray[np.uint8 | np.uint16]
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".tif", ".tiff"}


class CameraError(RuntimeError):
    """No usable frame could be had for a shot; the message says why."""


@dataclass(frozen=True)
class Shot:
    """What a capture is for: the waypoint and where the drone was when it was triggered."""

    waypoint_id: str
    lat: float
    lon: float
    rel_alt_m: float
    at: float


class Camera(Protocol):
    kind: Kind

    async def grab(self, shot: Shot) -> Frame: ...

    async def close(self) -> None: ...


SIM_FAULT_FILE = "sim-camera.json"  # in the agent's data dir


def schedule_sim_camera_fault(data_dir: Path, kind: str, from_shot: int) -> None:
    """Make the simulated camera of the agent using `data_dir` degrade its captures with
    `kind` ("blur" or "glare") from shot `from_shot` on (written atomically)."""
    path = data_dir / SIM_FAULT_FILE
    faults = json.loads(path.read_text()) if path.exists() else {}
    faults[kind] = from_shot
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(faults))
    tmp.replace(path)


class SimCamera:
    """Renders a synthetic PV frame for each shot, drawn from the waypoint, the shot count and
    the camera's `viewpoint` (its drone): two drones over one waypoint see different frames,
    as their real cameras would, so one drone's unlucky frame is not every drone's.

    Defects come from a JSON fault file the fleet simulation writes, read at each shot:
    {"blur": N} for motion blur and {"glare": N} for sun glare on the panels, each from the
    N-th shot of this camera on (N = 0: at once).
    """

    def __init__(self, kind: Kind, width: int, height: int, executor: Executor,
                 *, fault_file: Path | None = None, viewpoint: str = "") -> None:
        self.kind = kind
        self._viewpoint = viewpoint
        self.width, self.height = width, height
        self._executor = executor
        self._fault_file = fault_file
        self._shots = 0

    def _defects(self, shots: int) -> Defects:
        """The defects of the shot after `shots` earlier ones (reads the fault file: blocking)."""
        faults: dict[str, Any] = {}
        if self._fault_file is not None and self._fault_file.exists():
            try:
                faults = json.loads(self._fault_file.read_text())
            except (OSError, ValueError) as exc:
                log.warning("sim_camera_fault_file_unreadable", error=str(exc))

        def active(kind: str) -> bool:
            start = faults.get(kind)
            return isinstance(start, int) and not isinstance(start, bool) and shots >= start

        motion = 16.0 if active("blur") else 0.0
        glare = (Glare(x=0.45, y=0.5, radius=0.045, intensity=4.0),) if active("glare") else ()
        if self.kind == "thermal":
            glare = ()
        return Defects(motion_px=motion, motion_angle_deg=25.0, glare=glare)

    async def grab(self, shot: Shot) -> Frame:
        earlier = self._shots
        self._shots += 1
        seed = zlib.crc32(f"{self._viewpoint}/{shot.waypoint_id}".encode()) ^ self._shots

        def shoot() -> Frame:
            defects = self._defects(earlier)
            return render(self.kind, self.width, self.height, seed=seed, defects=defects)

        frame: Frame = await asyncio.get_running_loop().run_in_executor(self._executor, shoot)
        return frame

    async def close(self) -> None:
        return None


class DirectoryCamera:
    """Takes the first new image file that appears in a folder after the trigger."""

    def __init__(self, kind: Kind, folder: Path, executor: Executor, timeout_s: float) -> None:
        self.kind = kind
        self.folder = folder
        self._executor = executor
        self._timeout_s = timeout_s
        self._seen: set[str] = set(self._listing())

    def _listing(self) -> list[str]:
        try:
            return sorted(
                p.name for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES
            )
        except OSError as exc:
            raise CameraError(f"camera folder {self.folder}: {exc.strerror}") from None

    async def grab(self, shot: Shot) -> Frame:
        from quality.io import read_frame  # OpenCV import only when this source is used

        loop = asyncio.get_running_loop()
        deadline = time.monotonic() + self._timeout_s
        while time.monotonic() < deadline:
            names = await loop.run_in_executor(self._executor, self._listing)
            fresh = [n for n in names if n not in self._seen]
            if fresh:
                self._seen.update(fresh)
                path = self.folder / fresh[0]
                await asyncio.sleep(0.2)  # let the writer finish the file
                try:
                    decoded = await loop.run_in_executor(
                        self._executor, read_frame, path, self.kind
                    )
                except (OSError, ValueError) as exc:
                    raise CameraError(str(exc)) from None
                pixels = decoded.pixels
                return pixels[..., ::-1].copy() if pixels.ndim == 3 else pixels  # BGR -> RGB
            await asyncio.sleep(0.1)
        raise CameraError(f"no new image in {self.folder} within {self._timeout_s:g} s")

    async def close(self) -> None:
        return None


class OpenCVCamera:
    """A V4L2 device (index or /dev/videoN) or a stream URL opened with OpenCV."""

    def __init__(self, kind: Kind, source: str, executor: Executor) -> None:
        self.kind = kind
        self.source = source
        self._executor = executor
        self._capture: Any = None

    def _open(self) -> Any:
        import cv2

        target: int | str = int(self.source) if self.source.isdigit() else self.source
        capture = cv2.VideoCapture(target)
        if not capture.isOpened():
            raise CameraError(f"cannot open camera {self.source!r}")
        return capture

    def _read(self) -> Frame:
        import cv2

        if self._capture is None:
            self._capture = self._open()
        ok, frame = self._capture.read()
        if not ok or frame is None:
            self._capture.release()
            self._capture = None
            raise CameraError(f"camera {self.source!r} returned no frame")
        if self.kind == "rgb" and frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        return np.asarray(frame)

    async def grab(self, shot: Shot) -> Frame:
        return await asyncio.get_running_loop().run_in_executor(self._executor, self._read)

    async def close(self) -> None:
        if self._capture is not None:
            capture, self._capture = self._capture, None
            await asyncio.get_running_loop().run_in_executor(self._executor, capture.release)
