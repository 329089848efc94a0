"""A camera that writes its own files to a folder the agent reads (a USB or network share, a
synced card): each trigger takes the file the camera took at that moment, matched by time
(`agent.capture.file_match`), and the file is kept as the camera wrote it (copied, never
re-encoded: its EXIF and XMP are the camera's). The pixels are decoded only to score them.

When a file was taken: its EXIF DateTimeOriginal (with SubSecTimeOriginal) when the camera
wrote its zone (OffsetTimeOriginal), else the file's modification time: a camera's EXIF
clock without a zone is local time of unknown offset, and matching on it would be a guess.
A file is taken once its size held still over one poll (the camera finished writing it).
"""

from __future__ import annotations

import asyncio
import time
from concurrent.futures import Executor
from datetime import datetime
from pathlib import Path

import structlog
from PIL import ExifTags, Image

from agent.capture.file_match import CameraFile, FileMatcher
from agent.capture.sources import CameraError, Exposure, Shot
from quality import Kind
from quality.io import IMAGE_SUFFIXES

log = structlog.get_logger(__name__)

POLL_S = 0.1
EXIF_TIME_FORMAT = "%Y:%m:%d %H:%M:%S%z"


def exif_taken_at(path: Path) -> float | None:
    """When the image at `path` was taken by its EXIF, if it says so with a zone (blocking)."""
    try:
        with Image.open(path) as image:
            exif = image.getexif().get_ifd(ExifTags.IFD.Exif)
    except (OSError, ValueError, SyntaxError):
        return None
    when = exif.get(ExifTags.Base.DateTimeOriginal)
    zone = exif.get(ExifTags.Base.OffsetTimeOriginal)
    if not isinstance(when, str) or not isinstance(zone, str):
        return None
    try:
        taken = datetime.strptime(f"{when.strip()}{zone.strip()}", EXIF_TIME_FORMAT)
    except ValueError:
        return None
    subsec = str(exif.get(ExifTags.Base.SubsecTimeOriginal, "")).strip()
    fraction = float(f"0.{subsec}") if subsec.isdigit() else 0.0
    return taken.timestamp() + fraction


class DirectoryCamera:
    """Each shot takes the folder's file taken within `window_s` of the trigger (`shot.at`)."""

    def __init__(self, kind: Kind, folder: Path, executor: Executor, timeout_s: float,
                 *, window_s: float = 2.0, drone_id: str = "") -> None:
        self.kind = kind
        self.folder = folder
        self._executor = executor
        self._timeout_s = timeout_s
        self._sizes: dict[str, int] = {}
        self._times: dict[str, float] = {}
        self._matcher = FileMatcher(window_s, self._listing())
        self._log = log.bind(drone_id=drone_id, folder=str(folder))

    def _listing(self) -> list[str]:
        try:
            return sorted(p.name for p in self.folder.iterdir()
                          if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."))
        except OSError as exc:
            raise CameraError(f"camera folder {self.folder}: {exc.strerror}") from None

    def _settled(self) -> list[CameraFile]:
        """The new files whose size held still since the last poll, with when each was
        taken (blocking)."""
        settled = []
        for name in self._listing():
            path = self.folder / name
            try:
                info = path.stat()
            except OSError:
                continue
            before = self._sizes.get(name)
            self._sizes[name] = info.st_size
            if before != info.st_size or info.st_size == 0:
                continue
            if name not in self._times:
                self._times[name] = exif_taken_at(path) or info.st_mtime
            settled.append(CameraFile(name, self._times[name]))
        return settled

    async def grab(self, shot: Shot) -> Exposure:
        from quality.io import read_frame  # OpenCV import only when this source is used

        loop = asyncio.get_running_loop()
        deadline = time.monotonic() + self._timeout_s
        matcher = self._matcher
        matcher.add_trigger(shot.at)
        try:
            while True:
                files = await loop.run_in_executor(self._executor, self._settled)
                for stray in matcher.offer(files, time.time()):
                    self._log.warning("camera_file_unmatched", file=stray.name,
                                      taken_at=round(stray.taken_at, 3),
                                      window_s=matcher.window_s)
                found = matcher.claim(shot.at)
                if found is not None:
                    break
                if time.monotonic() >= deadline:
                    raise CameraError(f"no image in {self.folder} taken within "
                                      f"{matcher.window_s:g} s of the trigger, after "
                                      f"{self._timeout_s:g} s")
                await asyncio.sleep(POLL_S)
        finally:
            matcher.remove_trigger(shot.at)
        path = self.folder / found.name
        try:
            decoded = await loop.run_in_executor(self._executor, read_frame, path, self.kind)
        except (OSError, ValueError) as exc:
            raise CameraError(str(exc)) from None
        pixels = decoded.pixels
        pixels = pixels[..., ::-1].copy() if pixels.ndim == 3 else pixels  # BGR -> RGB
        return Exposure(pixels, shot, original=path)

    async def close(self) -> None:
        return None
