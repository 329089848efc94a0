"""A MAVLink camera component (compid 100) on the vehicle: enough of the camera protocol that
MAVSDK's camera plugin accepts it, and captures that report where the picture was taken.

IMAGE_START_CAPTURE is accepted addressed to the camera or to the autopilot (PX4 forwards it
to its camera); each picture is announced with CAMERA_IMAGE_CAPTURED from the camera.
"""

from __future__ import annotations

import math
import time

from mavlink_sim.dialect import CAMERA_COMPID, MAVLinkMessage, mavlink
from mavlink_sim.vehicle import Vehicle

M = mavlink
STORAGE_MIB = 64_000.0
IMAGE_MIB = 8.0


def _fixed(text: str, size: int) -> list[int]:
    raw = text.encode()[:size]
    return list(raw) + [0] * (size - len(raw))


class Camera:
    """Capture state of the vehicle's camera; pure, fed with simulated time."""

    def __init__(self) -> None:
        self.image_count = 0
        self.interval_s = 0.0
        self.remaining = 0  # images left in an interval capture; -1: until stopped
        self._next_shot = math.inf

    def heartbeat(self) -> MAVLinkMessage:
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3
        )

    def information(self, boot_ms: int) -> MAVLinkMessage:
        flags = M.CAMERA_CAP_FLAGS_CAPTURE_IMAGE
        return M.MAVLink_camera_information_message(
            boot_ms,
            _fixed("pvswarm", 32),
            _fixed("SimCam RGB", 32),
            1,
            8.0,
            6.17,
            4.55,
            4000,
            3000,
            0,
            flags,
            0,
            b"",
            0,
            0,
        )

    def settings(self, boot_ms: int) -> MAVLinkMessage:
        return M.MAVLink_camera_settings_message(boot_ms, M.CAMERA_MODE_IMAGE, 1.0, math.nan)

    def storage(self, boot_ms: int) -> MAVLinkMessage:
        used = min(STORAGE_MIB, self.image_count * IMAGE_MIB)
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
        status = 3 if self.remaining else 0  # 3: interval capture running, 0: idle
        available = STORAGE_MIB - min(STORAGE_MIB, self.image_count * IMAGE_MIB)
        return M.MAVLink_camera_capture_status_message(
            boot_ms, status, 0, self.interval_s, 0, available, self.image_count
        )

    def start(self, interval_s: float, count: int, sim_time: float) -> bool:
        """IMAGE_START_CAPTURE: one shot (count 1) or a series; False for invalid params."""
        if not (math.isfinite(interval_s) and interval_s >= 0.0) or count < 0:
            return False
        if count == 1:
            self.remaining = 0
            return True
        if interval_s <= 0.0:
            return False
        self.interval_s = interval_s
        self.remaining = -1 if count == 0 else count
        self._next_shot = sim_time
        return True

    def stop(self) -> None:
        self.remaining = 0
        self._next_shot = math.inf

    def due(self, sim_time: float) -> int:
        """Number of series shots due by `sim_time`."""
        shots = 0
        while self.remaining and sim_time >= self._next_shot:
            shots += 1
            self._next_shot += self.interval_s
            if self.remaining > 0:
                self.remaining -= 1
        if not self.remaining:
            self._next_shot = math.inf
        return shots

    def captured(self, vehicle: Vehicle, boot_ms: int, quaternion: list[float]) -> MAVLinkMessage:
        """CAMERA_IMAGE_CAPTURED for a picture taken now, where the vehicle is."""
        lat, lon = vehicle.lat_lon
        index = self.image_count
        self.image_count += 1
        return M.MAVLink_camera_image_captured_message(
            boot_ms,
            int(time.time() * 1e6),
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            round(vehicle.alt_amsl * 1000),
            round(vehicle.alt_rel * 1000),
            quaternion,
            index,
            1,
            f"sim://img_{index:05d}.jpg".encode(),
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

__all__ = ["CAMERA_COMPID", "CAMERA_REQUESTS", "LEGACY_CAMERA_REQUESTS", "Camera"]
