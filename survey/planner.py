"""The coverage planner: a plant, a camera and the asked ground resolution and overlaps in;
the altitude, speed, flight lines and passes out, or PlanRefused with the reason.

* altitude from the GSD (pinhole, `survey.camera`), refused above the ceiling or below
  the lowest safe altitude;
* tables grouped into blocks by orientation and adjacency (`survey.rows`);
* per block, lines parallel to the rows, `footprint across x (1 - side overlap)` apart
  (`survey.layout`), cut into passes where the line's band holds no table for more than
  `max_gap_m` (`survey.passes`);
* captures `footprint along x (1 - front overlap)` apart (`survey.captures`);
* every table point lies inside some capture's footprint at least `EDGE_MARGIN` of the
  footprint's size away from its edges (room for position and heading error);
* the speed is the least of the blur limit (`camera.max_speed_m_s`), `max_speed_m_s` and
  the capture spacing over `min_capture_interval_s`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from survey.camera import CameraModel
from survey.defaults import (
    DEFAULT_CEILING_M,
    DEFAULT_FRONT_OVERLAP,
    DEFAULT_MAX_GAP_M,
    DEFAULT_MIN_ALTITUDE_M,
    DEFAULT_MIN_CAPTURE_INTERVAL_S,
    DEFAULT_SIDE_OVERLAP,
)
from survey.geo import EnuFrame
from survey.launch_sites import LaunchSite
from survey.layout import BlockFrame, block_lines
from survey.limits import MAX_CAPTURES
from survey.passes import Pass, PassGeometry, axis_of_heading, block_passes
from survey.plant import Plant, Target
from survey.rows import Table, group_blocks

EDGE_MARGIN = 0.1
"""Fraction of the footprint's length and width kept as margin between any table point and
the edge of the frame that images it."""
MIN_OVERLAP = 2 * EDGE_MARGIN
MAX_OVERLAP = 0.95
MIN_SPEED_M_S = 0.5
"""Slowest ground speed a multicopter holds steadily along a line."""
MAX_SPEED_M_S = 20.0
"""Fastest speed that may be asked for."""
MIN_GSD_M, MAX_GSD_M = 0.001, 1.0


class PlanRefused(ValueError):
    """The plan cannot be made as asked; the message says why."""


@dataclass(frozen=True)
class PlanSettings:
    """What the operator asks for."""

    gsd_m: float
    front_overlap: float = DEFAULT_FRONT_OVERLAP
    side_overlap: float = DEFAULT_SIDE_OVERLAP
    max_speed_m_s: float | None = None
    ceiling_m: float = DEFAULT_CEILING_M
    min_altitude_m: float = DEFAULT_MIN_ALTITUDE_M
    max_gap_m: float | None = None
    """Gaps without tables up to this are flown over, longer ones cut the line. None: 5 m
    along the rows (the gaps within a row are bridged, roads are not); with a
    `line_heading_deg`, the length one frame spans with its margins (the gaps between rows
    crossed are bridged, wider ones are not)."""
    min_capture_interval_s: float = DEFAULT_MIN_CAPTURE_INTERVAL_S
    line_heading_deg: float | None = None
    """Compass heading of every flight line, instead of along each block's rows (to fly
    fixed-tilt rows across, or to follow an imported survey's angle)."""


@dataclass(frozen=True)
class CoveragePlan:
    """A coverage mission: where, how high and how fast to fly, and what to image."""

    camera: CameraModel
    settings: PlanSettings
    frame: EnuFrame
    targets: tuple[Target, ...]
    passes: tuple[Pass, ...]
    altitude_m: float
    speed_m_s: float
    speed_limited_by: str
    footprint_m: tuple[float, float]
    line_spacing_m: float
    capture_spacing_m: float
    launch_sites: tuple[LaunchSite, ...] = ()
    """Where the drones take off and land (`survey.launch_sites`); none: the operator's
    choice (the simulation's default beside the plant)."""

    @property
    def blur_limit_m_s(self) -> float:
        return self.camera.max_speed_m_s(self.altitude_m)

    def pass_ends_lonlat(self, p: Pass) -> tuple[tuple[float, float], tuple[float, float]]:
        """((lon, lat) of start, (lon, lat) of end)."""
        ends = self.frame.to_lonlat([p.start, p.end])
        return ((float(ends[0, 0]), float(ends[0, 1])), (float(ends[1, 0]), float(ends[1, 1])))


def _finite(value: float, name: str, low: float, high: float) -> None:
    if not (math.isfinite(value) and low <= value <= high):
        raise PlanRefused(f"{name} {value:g} is outside {low:g}..{high:g}")


def check_settings(settings: PlanSettings) -> None:
    """Refuse settings out of their ranges, naming the one that is wrong."""
    _finite(settings.gsd_m * 100, "GSD (cm/px)", MIN_GSD_M * 100, MAX_GSD_M * 100)
    _finite(settings.front_overlap, "front overlap", MIN_OVERLAP, MAX_OVERLAP)
    _finite(settings.side_overlap, "side overlap", MIN_OVERLAP, MAX_OVERLAP)
    if settings.max_speed_m_s is not None:
        _finite(settings.max_speed_m_s, "max speed (m/s)", MIN_SPEED_M_S, MAX_SPEED_M_S)
    _finite(settings.ceiling_m, "ceiling (m)", 1.0, 10_000.0)
    _finite(settings.min_altitude_m, "minimum altitude (m)", 0.5, settings.ceiling_m)
    if settings.max_gap_m is not None:
        _finite(settings.max_gap_m, "largest gap flown over (m)", 0.0, 1_000.0)
    _finite(settings.min_capture_interval_s, "capture interval (s)", 0.0, 60.0)
    if settings.line_heading_deg is not None:
        _finite(settings.line_heading_deg, "line heading (deg)", -360.0, 360.0)


def altitude_for(camera: CameraModel, settings: PlanSettings) -> float:
    """The altitude the GSD needs, or PlanRefused when the camera cannot give it safely."""
    altitude = camera.altitude_for_gsd(settings.gsd_m)
    gsd_cm = settings.gsd_m * 100
    if altitude > settings.ceiling_m:
        coarsest = camera.gsd_m(settings.ceiling_m) * 100
        raise PlanRefused(
            f"{gsd_cm:g} cm/px with {camera.name} needs {altitude:.1f} m, above the "
            f"{settings.ceiling_m:g} m ceiling (the coarsest GSD under it is "
            f"{coarsest:.2f} cm/px)")
    if altitude < settings.min_altitude_m:
        finest = camera.gsd_m(settings.min_altitude_m) * 100
        raise PlanRefused(
            f"{gsd_cm:g} cm/px with {camera.name} needs {altitude:.1f} m, below the lowest "
            f"safe altitude of {settings.min_altitude_m:g} m (the finest GSD there is "
            f"{finest:.2f} cm/px)")
    return altitude


def speed_for(camera: CameraModel, settings: PlanSettings, altitude_m: float,
              capture_spacing_m: float) -> tuple[float, str]:
    """(ground speed, what limits it): blur, max-speed or capture-rate."""
    limits = [(camera.max_speed_m_s(altitude_m), "blur")]
    if settings.max_speed_m_s is not None:
        limits.append((settings.max_speed_m_s, "max-speed"))
    if settings.min_capture_interval_s > 0:
        limits.append((capture_spacing_m / settings.min_capture_interval_s, "capture-rate"))
    speed, reason = min(limits, key=lambda lim: lim[0])
    if speed < MIN_SPEED_M_S:
        raise PlanRefused(f"the {reason} limit allows only {speed:.2f} m/s, slower than the "
                          f"{MIN_SPEED_M_S:g} m/s a multicopter holds steadily "
                          f"(at {altitude_m:.1f} m with {camera.name})")
    return speed, reason


def gap_flown_over(settings: PlanSettings, along_reach_m: float) -> float:
    """The longest gap without tables a line flies over (see PlanSettings.max_gap_m)."""
    if settings.max_gap_m is not None:
        return settings.max_gap_m
    return DEFAULT_MAX_GAP_M if settings.line_heading_deg is None else 2 * along_reach_m


def tables_of(targets: tuple[Target, ...]) -> list[Table]:
    """One table per polygon (each part of a multi-part target is a table of its own)."""
    tables: list[Table] = []
    for target in targets:
        parts = target.enu.geoms if target.enu.geom_type == "MultiPolygon" else [target.enu]
        tables.extend(Table(target.id, part) for part in parts)
    return tables


def plan_coverage(plant: Plant, camera: CameraModel, settings: PlanSettings) -> CoveragePlan:
    """Plan the coverage of `plant` with `camera`; PlanRefused says why it cannot be done."""
    check_settings(settings)
    altitude = altitude_for(camera, settings)
    along, across = camera.footprint_m(altitude)
    capture_spacing = along * (1.0 - settings.front_overlap)
    line_spacing = across * (1.0 - settings.side_overlap)
    speed, limited_by = speed_for(camera, settings, altitude, capture_spacing)
    reach = along * (0.5 - EDGE_MARGIN)
    geometry = PassGeometry(altitude, speed, capture_spacing, along_reach_m=reach,
                            max_gap_m=gap_flown_over(settings, reach))
    passes: list[Pass] = []
    captures = 0
    for grouped in group_blocks(tables_of(plant.targets), join_m=line_spacing):
        block = grouped if settings.line_heading_deg is None else replace(
            grouped, axis_deg=axis_of_heading(settings.line_heading_deg))
        frame = BlockFrame(block.axis_deg)
        lines, local = block_lines(block, frame, line_spacing, across * (0.5 - EDGE_MARGIN))
        block_work = block_passes(block, frame, lines, local, geometry)
        captures += sum(p.captures for p in block_work)
        if captures > MAX_CAPTURES:
            raise PlanRefused(f"more than {MAX_CAPTURES} captures: the plant is too large "
                              "for one plan at this GSD (split it, or plan a coarser GSD)")
        passes.extend(block_work)
    return CoveragePlan(camera, settings, plant.frame, plant.targets, tuple(passes), altitude,
                        speed, limited_by, (along, across), line_spacing, capture_spacing)
