"""A MAVLink camera component (compid 100) speaking camera protocol v2, as MAVSDK's camera
plugin expects: CAMERA_INFORMATION (the model's resolution, sensor size and focal length),
CAMERA_SETTINGS, STORAGE_INFORMATION, CAMERA_CAPTURE_STATUS, and one CAMERA_IMAGE_CAPTURED
per exposure with the pose it was taken at (sans-IO; the autopilot hands it the pose).

The camera is one of `survey.camera`'s models (`thermal-640`, `rgb-20mp` or a TOML file), so
the stub presents the same sensor the plan was made for. It cannot expose faster than
MIN_INTERVAL_S: an interval capture asking for more is refused, and a trigger that comes
too early is reported as a failed capture (capture_result 0), as a busy camera reports it.
The last CAPTURE_HISTORY captures are kept so a client can ask for one it missed
(REQUEST_MESSAGE CAMERA_IMAGE_CAPTURED with the index, which MAVSDK does by itself).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mavlink_sim.dialect import CAMERA_COMPID, MAVLinkMessage, mavlink
from survey.camera import CameraModel, camera_preset

M = mavlink
DEFAULT_CAMERA = "rgb-20mp"
VENDOR = "pvswarm"
STORAGE_MIB = 64_000.0
MIN_INTERVAL_S = 0.5
CAPTURE_HISTORY = 1000
MAX_SHOTS_PER_UPDATE = 10  # an interval capture catches up on at most this many per tick
CAPTURE_IDLE = 0
CAPTURE_INTERVAL_RUNNING = 3
CAPTURE_OK = 1
CAPTURE_FAILED = 0


@dataclass(frozen=True)
class Pose:
    """Where, how and when a picture is taken (the autopilot's state at the exposure)."""

    lat: float
    lon: float
    alt_amsl: float
    alt_rel: float
    q: tuple[float, float, float, float]
    boot_ms: int
    unix_s: float


def _fixed(text: str, size: int) -> list[int]:
    raw = text.encode()[:size]
    return list(raw) + [0] * (size - len(raw))


def image_mib(model: CameraModel) -> float:
    """Storage one frame takes: a 16-bit radiometric TIFF, or a JPEG of ~0.5 byte/pixel."""
    bytes_per_pixel = 2.0 if model.kind == "thermal" else 0.5
    return model.width_px * model.height_px * bytes_per_pixel / 2**20


class Camera:
    """Capture state of the vehicle's camera; pure, fed with simulated time and poses."""

    def __init__(self, model: CameraModel | None = None) -> None:
        self.model = model or camera_preset(DEFAULT_CAMERA)
        self.image_count = 0
        self.interval_s = 0.0
        self.remaining = 0  # images left in an interval capture; -1: until stopped
        self.failed_captures = 0
        self._next_shot = math.inf
        self._last_exposure = -math.inf
        self._history: deque[MAVLinkMessage] = deque(maxlen=CAPTURE_HISTORY)
        self._image_mib = image_mib(self.model)

    # --- messages -----------------------------------------------------------------------

    def heartbeat(self) -> MAVLinkMessage:
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3
        )

    def information(self, boot_ms: int) -> MAVLinkMessage:
        m = self.model
        sensor_w = m.width_px * m.pixel_pitch_um / 1000.0
        sensor_h = m.height_px * m.pixel_pitch_um / 1000.0
        return M.MAVLink_camera_information_message(
            boot_ms,
            _fixed(VENDOR, 32),
            _fixed(f"SimCam {m.name}", 32),
            1,
            m.focal_mm,
            sensor_w,
            sensor_h,
            m.width_px,
            m.height_px,
            0,
            M.CAMERA_CAP_FLAGS_CAPTURE_IMAGE,
            0,
            b"",
            0,
            0,
        )

    def settings(self, boot_ms: int) -> MAVLinkMessage:
        return M.MAVLink_camera_settings_message(boot_ms, M.CAMERA_MODE_IMAGE, 1.0, math.nan)

    def _used_mib(self) -> float:
        return min(STORAGE_MIB, self.image_count * self._image_mib)

    def storage(self, boot_ms: int) -> MAVLinkMessage:
        used = self._used_mib()
        return M.MAVLink_storage_information_message(
            boot_ms,
            1,
            1,
            M.STORAGE_STATUS_READY,
            STORAGE_MIB,
            used,
            STORAGE_MIB - used,
            100.0,
            60.0,
            M.STORAGE_TYPE_SD,
            b"sd",
            M.STORAGE_USAGE_FLAG_SET | M.STORAGE_USAGE_FLAG_PHOTO,
        )

    def capture_status(self, boot_ms: int) -> MAVLinkMessage:
        status = CAPTURE_INTERVAL_RUNNING if self.remaining else CAPTURE_IDLE
        return M.MAVLink_camera_capture_status_message(
            boot_ms, status, 0, self.interval_s, 0, STORAGE_MIB - self._used_mib(),
            self.image_count,
        )

    def replay(self, index: int) -> MAVLinkMessage | None:
        """The CAMERA_IMAGE_CAPTURED of image `index` (-1: the last), if still kept."""
        if not self._history:
            return None
        if index == -1:
            return self._history[-1]
        first = self._history[0].image_index
        if not first <= index < first + len(self._history):
            return None
        return self._history[index - first]

    # --- capturing ----------------------------------------------------------------------

    def start(self, interval_s: float, count: int, sim_time: float) -> bool:
        """IMAGE_START_CAPTURE: one shot (count 1) or a series; False when it cannot be done."""
        if not (math.isfinite(interval_s) and interval_s >= 0.0) or count < 0:
            return False
        if count == 1:
            return True
        if interval_s < MIN_INTERVAL_S:
            return False
        self.interval_s = interval_s
        self.remaining = -1 if count == 0 else count
        self._next_shot = sim_time
        return True

    def stop(self) -> None:
        self.remaining = 0
        self._next_shot = math.inf

    def due(self, sim_time: float) -> int:
        """Series shots due by `sim_time`; after a stall, the missed ones are skipped."""
        if not self.remaining or sim_time < self._next_shot:
            return 0
        behind = math.floor((sim_time - self._next_shot) / self.interval_s) + 1
        shots = min(behind, MAX_SHOTS_PER_UPDATE)
        if self.remaining > 0:
            shots = min(shots, self.remaining)
            self.remaining -= shots
        self._next_shot += behind * self.interval_s
        if not self.remaining:
            self._next_shot = math.inf
        return shots

    def capture(self, pose: Pose) -> MAVLinkMessage:
        """Expose once at `pose`: CAMERA_IMAGE_CAPTURED (failed if the camera is still busy)."""
        exposure_s = pose.boot_ms / 1000.0
        ok = exposure_s - self._last_exposure >= MIN_INTERVAL_S - 1e-3
        if ok:
            self._last_exposure = exposure_s
        else:
            self.failed_captures += 1
        index = self.image_count
        self.image_count += 1
        extension = "tiff" if self.model.kind == "thermal" else "jpg"
        url = f"sim://img_{index:05d}.{extension}" if ok else ""
        msg = image_captured(pose, index, ok=ok, file_url=url)
        self._history.append(msg)
        return msg


def image_captured(
    pose: Pose, index: int, *, ok: bool = True, file_url: str = ""
) -> MAVLinkMessage:
    """CAMERA_IMAGE_CAPTURED for an exposure at `pose`: the camera's report, or the autopilot's
    own for a trigger it fired (PX4's camera_feedback, sent from compid 1 with no file)."""
    return M.MAVLink_camera_image_captured_message(
        pose.boot_ms,
        int(pose.unix_s * 1e6),
        0,
        round(pose.lat * 1e7),
        round(pose.lon * 1e7),
        round(pose.alt_amsl * 1000),
        round(pose.alt_rel * 1000),
        list(pose.q),
        index,
        CAPTURE_OK if ok else CAPTURE_FAILED,
        file_url.encode(),
    )


CAMERA_REQUESTS = {
    M.MAVLINK_MSG_ID_CAMERA_INFORMATION: "information",
    M.MAVLINK_MSG_ID_CAMERA_SETTINGS: "settings",
    M.MAVLINK_MSG_ID_STORAGE_INFORMATION: "storage",
    M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS: "capture_status",
}
LEGACY_CAMERA_REQUESTS = {
    M.MAV_CMD_REQUEST_CAMERA_INFORMATION: "information",
    M.MAV_CMD_REQUEST_CAMERA_SETTINGS: "settings",
    M.MAV_CMD_REQUEST_STORAGE_INFORMATION: "storage",
    M.MAV_CMD_REQUEST_CAMERA_CAPTURE_STATUS: "capture_status",
}

__all__ = ["CAMERA_COMPID", "CAMERA_REQUESTS", "LEGACY_CAMERA_REQUESTS", "Camera", "Pose"]
