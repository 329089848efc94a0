"""A camera's attitude from a MAVLink quaternion, as compass yaw, pitch and roll in degrees.

MAVLink reports a camera's (or gimbal's) attitude as a quaternion (w, x, y, z) rotating the
camera frame (x along the optical axis, y right, z down) into the earth's north-east-down
frame (`CAMERA_IMAGE_CAPTURED.q`, a gimbal's earth-frame attitude). Its Z-Y-X Euler angles
break down at nadir, the one pitch a survey camera is held at: there yaw and roll are one
rotation, and the textbook formula returns whatever the rounding leaves (a 97 deg heading
at pitch -90 comes out as yaw 90, roll 14). `camera_angles` keeps the image's orientation
there: roll 0 and the yaw of the image's top edge, so the footprint (`survey.projection`)
stays right.
"""

from __future__ import annotations

import math

LOCKED = 1e-6
"""Below this horizontal component the optical axis is vertical (gimbal lock)."""


def camera_angles(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """(compass yaw in [0, 360), pitch (-90 = straight down), roll), degrees, of the camera
    whose attitude is the quaternion (w, x, y, z); ValueError for a non-finite or zero one."""
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm == 0.0:
        raise ValueError(f"not an attitude quaternion: ({w}, {x}, {y}, {z})")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    r00, r10, r20 = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
    r21, r22 = 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    r02, r12 = 2 * (x * z + w * y), 2 * (y * z - w * x)
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, -r20))))
    if math.hypot(r00, r10) > LOCKED:
        yaw = math.degrees(math.atan2(r10, r00))
        roll = math.degrees(math.atan2(r21, r22))
    else:  # the image's top edge is the camera's -z axis (down: +z), now horizontal
        sign = 1.0 if pitch < 0 else -1.0
        yaw = math.degrees(math.atan2(-sign * r12, -sign * r02))
        roll = 0.0
    return yaw % 360.0, pitch, roll
