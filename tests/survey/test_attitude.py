"""A camera's attitude from MAVLink quaternions: right at nadir, where Euler angles lock."""

from __future__ import annotations

import math

import pytest

from survey.attitude import camera_angles


def quaternion(yaw: float, pitch: float, roll: float = 0.0) -> tuple[float, float, float, float]:
    """The Z-Y-X rotation (degrees), as MAVLink's (w, x, y, z)."""
    cr, sr = math.cos(math.radians(roll) / 2), math.sin(math.radians(roll) / 2)
    cp, sp = math.cos(math.radians(pitch) / 2), math.sin(math.radians(pitch) / 2)
    cy, sy = math.cos(math.radians(yaw) / 2), math.sin(math.radians(yaw) / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


@pytest.mark.parametrize("yaw", [0.0, 7.0, 97.0, 183.5, 271.0, 359.0])
@pytest.mark.parametrize("pitch", [-90.0, -89.99, -80.0, -30.0, 0.0])
def test_yaw_and_pitch_come_back_at_every_pitch_nadir_included(yaw: float, pitch: float) -> None:
    got_yaw, got_pitch, got_roll = camera_angles(*quaternion(yaw, pitch))
    assert abs((got_yaw - yaw + 180) % 360 - 180) < 1e-6
    assert got_pitch == pytest.approx(pitch, abs=1e-6)
    assert got_roll == pytest.approx(0.0, abs=1e-6)


def test_roll_is_read_off_nadir_and_a_bad_quaternion_refused() -> None:
    yaw, pitch, roll = camera_angles(*quaternion(30.0, -40.0, 5.0))
    assert (yaw, pitch, roll) == pytest.approx((30.0, -40.0, 5.0))
    assert camera_angles(*[2 * v for v in quaternion(10.0, -90.0)])[0] == pytest.approx(10.0)
    for bad in [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0)]:
        with pytest.raises(ValueError, match="quaternion"):
            camera_angles(*bad)
