"""Where a frame looks: the homography between flat ground and the image for a camera pose.

Frames: the world is local ENU metres (x east, y north, z up, the ground at z = 0). The
camera follows OpenCV (x right, y down in the image, z along the optical axis). Heading is
degrees clockwise from north (MAVLink's yaw); gimbal pitch is degrees from the horizon,
-90 looking straight down; roll turns the image about the optical axis. At heading 0 and
pitch -90 the image's top edge faces north and its right edge east.

One piece of math serves both directions: the simulation draws the ground into a frame
with `ground_to_image`, and coverage maps a frame's corners back to the ground with its
inverse (`footprint`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from survey.camera import CameraModel

NADIR_DEG = -90.0
Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class Pose:
    """Camera position (ENU metres, `up_m` above the ground) and attitude (degrees)."""

    east_m: float
    north_m: float
    up_m: float
    heading_deg: float = 0.0
    pitch_deg: float = NADIR_DEG
    roll_deg: float = 0.0


def rotation(pose: Pose) -> Matrix:
    """World-to-camera rotation: rows are the camera's x, y, z axes in ENU."""
    yaw, pitch, roll = (math.radians(a) for a in (pose.heading_deg, pose.pitch_deg, pose.roll_deg))
    forward = np.array([math.sin(yaw), math.cos(yaw), 0.0])
    right = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    z = math.cos(pitch) * forward + math.sin(pitch) * up
    x = right
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return np.vstack([x, y, z])


def intrinsics(camera: CameraModel) -> Matrix:
    f = camera.focal_px
    return np.array([[f, 0.0, camera.width_px / 2], [0.0, f, camera.height_px / 2],
                     [0.0, 0.0, 1.0]])


def ground_to_image(camera: CameraModel, pose: Pose) -> Matrix:
    """3x3 homography from ground (east, north, 1) to pixels (u, v, 1)."""
    r = rotation(pose)
    centre = np.array([pose.east_m, pose.north_m, pose.up_m])
    t = -r @ centre
    return np.asarray(intrinsics(camera) @ np.column_stack([r[:, 0], r[:, 1], t]), dtype=np.float64)


def footprint(camera: CameraModel, pose: Pose) -> Matrix:
    """The ground quadrilateral the frame sees (4 x 2 ENU metres: the image's top-left,
    top-right, bottom-right, bottom-left corners). ValueError when a corner's ray misses the
    ground (the frame holds the horizon)."""
    if pose.up_m <= 0:
        raise ValueError(f"camera {pose.up_m:g} m above the ground: no footprint")
    w, h = camera.width_px, camera.height_px
    corners = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]])
    rays_cam = corners @ np.linalg.inv(intrinsics(camera)).T
    rays_world = rays_cam @ rotation(pose)
    if np.any(rays_world[:, 2] >= -1e-9):
        raise ValueError("a corner of the frame looks above the horizon: no footprint")
    scale = -pose.up_m / rays_world[:, 2]
    ground = rays_world[:, :2] * scale[:, None]
    return np.asarray(ground + np.array([pose.east_m, pose.north_m]), dtype=np.float64)


def gsd_at_centre_m(camera: CameraModel, pose: Pose) -> float:
    """Metres per pixel where the optical axis meets the ground, in the coarser direction
    (a tilted camera stretches pixels along the tilt by 1/cos of the incidence angle)."""
    axis = rotation(pose)[2]
    if axis[2] >= -1e-9:
        raise ValueError("the optical axis does not meet the ground")
    cos_incidence = -float(axis[2])
    slant = pose.up_m / cos_incidence
    return slant / camera.focal_px / cos_incidence
