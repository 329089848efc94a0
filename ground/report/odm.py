"""OpenDroneMap's image geolocation file, `geo.txt`: the projection on the first line
(`EPSG:4326`), then one line per image, whitespace-separated:
`image_name lon lat alt [yaw pitch roll]` (ODM 2's documented format; for EPSG:4326, x is
the longitude and y the latitude). The angles are ODM's own convention: yaw the compass
heading of the image's top edge, pitch 0 straight down (DJI's gimbal pitch + 90), roll;
they are written only when the sidecar holds the camera's pitch and a heading. Put the
file beside ODM's `images/` folder holding the listed frames."""

from __future__ import annotations

from collections.abc import Sequence

from ground.report.captures import Capture, Problem

PROJECTION = "EPSG:4326"
NADIR_PITCH_DEG = -90.0
DEGREE_DECIMALS = 8


def odm_angles(capture: Capture) -> tuple[float, float, float] | None:
    """(yaw, pitch, roll) in ODM's convention, or None when the camera's attitude is not
    known."""
    s = capture.sidecar
    yaw = s.gimbal_yaw_deg if s.gimbal_yaw_deg is not None else s.flight_yaw_deg
    if s.gimbal_pitch_deg is None or yaw is None:
        return None
    roll = s.gimbal_roll_deg if s.gimbal_roll_deg is not None else 0.0
    return yaw % 360.0, s.gimbal_pitch_deg - NADIR_PITCH_DEG, roll


def geo_lines(captures: Sequence[Capture]) -> tuple[list[str], list[Problem]]:
    """The lines of geo.txt for the present frames among `captures` (names must be unique:
    ODM's images folder is flat)."""
    lines = [PROJECTION]
    problems: list[Problem] = []
    names: set[str] = set()
    for capture in captures:
        if capture.frame_path is None:
            continue
        s = capture.sidecar
        if s.file in names:
            problems.append(Problem(str(capture.sidecar_path.name),
                                    f"a second frame named {s.file}: left out of geo.txt"))
            continue
        names.add(s.file)
        line = (f"{s.file} {s.lon:.{DEGREE_DECIMALS}f} {s.lat:.{DEGREE_DECIMALS}f} "
                f"{s.gps_altitude_m:.3f}")
        angles = odm_angles(capture)
        if angles is not None:
            line += " " + " ".join(f"{a:.2f}" for a in angles)
        lines.append(line)
    return lines, problems
