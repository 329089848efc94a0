"""A small JPEG of each rejected capture, sent once to the fleet so an operator's live view can
show what the quality check saw; rate-limited so a failing camera cannot flood the link."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np
import structlog
from numpy.typing import NDArray

from agent.capture.sources import Frame, Shot
from agent.messages import THUMBNAIL_MAX_BYTES, RejectThumbnail
from swarmlink import SwarmLinkClient

log = structlog.get_logger(__name__)

THUMBNAIL_LONG_SIDE_PX = 192
JPEG_QUALITIES = (70, 50, 30)
THERMAL_STRETCH_PERCENTILES = (1.0, 99.0)
MIN_INTERVAL_S = 2.0
"""Wall seconds between two thumbnails of one drone: a rejection in between sends none."""
MAX_REASONS = 8
MAX_REASON_CHARS = 200


def encode_thumbnail(frame: Frame, max_bytes: int = THUMBNAIL_MAX_BYTES) -> bytes | None:
    """`frame` (RGB, or 8/16-bit thermal stretched by percentiles) as a JPEG whose long side
    is THUMBNAIL_LONG_SIDE_PX, at the best quality that fits `max_bytes`; None if none does.
    Blocking (OpenCV): run it in an executor."""
    import cv2

    height, width = frame.shape[:2]
    scale = THUMBNAIL_LONG_SIDE_PX / max(height, width)
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    small: NDArray[Any] = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
    if small.ndim == 3:
        small = cv2.cvtColor(small, cv2.COLOR_RGB2BGR)
    else:
        low, high = np.percentile(small, THERMAL_STRETCH_PERCENTILES)
        span = max(float(high - low), 1.0)
        small = np.clip((small.astype(np.float32) - low) * (255.0 / span), 0, 255).astype(np.uint8)
    for quality in JPEG_QUALITIES:
        ok, data = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if ok and len(data) <= max_bytes:
            return bytes(data.tobytes())
    return None


class RejectThumbnails:
    """Sends the thumbnail of a rejected capture (`send`, one call from the capture path).

    Drones register the message with a handler that ignores it, so a peer's thumbnail is
    not counted as an unknown message type.
    """

    def __init__(self, client: SwarmLinkClient, executor: Executor, *,
                 min_interval_s: float = MIN_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.client = client
        self._executor = executor
        self._min_interval_s = min_interval_s
        self._clock = clock
        self._last_sent: float | None = None
        self.sent = 0
        self.skipped = 0
        self._log = log.bind(drone_id=client.self_id)
        client.register(RejectThumbnail, lambda _msg, _sender: None)

    async def send(self, mission_id: str, capture_id: str, shot: Shot, frame: Frame,
                   reasons: Sequence[str]) -> None:
        """Encode (in the executor) and send, unless one was sent less than the interval ago."""
        now = self._clock()
        if self._last_sent is not None and now - self._last_sent < self._min_interval_s:
            self.skipped += 1
            return
        self._last_sent = now
        loop = asyncio.get_running_loop()
        try:
            jpeg = await loop.run_in_executor(self._executor, encode_thumbnail, frame)
        except Exception as exc:  # cv2.error and friends: a thumbnail is never worth a capture
            self._log.warning("thumbnail_failed", capture_id=capture_id, error=repr(exc))
            return
        if jpeg is None or not mission_id:
            return
        message = RejectThumbnail(
            mission_id=mission_id, capture_id=capture_id, waypoint_id=shot.waypoint_id,
            lat=shot.lat, lon=shot.lon, jpeg=jpeg,
            reasons=tuple(r[:MAX_REASON_CHARS] for r in reasons[:MAX_REASONS]),
        )
        with contextlib.suppress(ValueError, RuntimeError):  # stopping, or a NaN position
            self.client.forward(RejectThumbnail, message)
            self.sent += 1
