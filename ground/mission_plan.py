"""A plan file as a mission's work: a coverage plan written by `pvswarm plan` (its passes, with
everything a drone needs to fly and judge them) or any other plan file (`ground.plan_file`:
points). `pvswarm mission start`, `pvswarm sim --plan` and `pvswarm auction run --plan` read
plans through here.

A coverage plan becomes one work item per pass: a `Target` at the pass's start and altitude,
and a `PassSpec` of the same id (other end, speed, heading, capture spacing and count, band,
reach) in the spec's `CoverageSpec`, with the plan's camera, GSD and frame origin. The target
tables stay on the ground side (the report judges coverage from them); a drone judges its
frames against the passes' cells.

A QGroundControl plan's Survey or Corridor Scan (`ground.plan_survey`) is a coverage plan the
same way. Whatever the file, the work carries the plan's geofence and rally points, its home,
its launch sites (`sites`: the plan's `role: "launch"` Points, else its home as the one site;
`with_sites` puts the command line's in their place, checked) and its notes (items not flown
as written: `ground.plan_contents`); a caller sends nothing until `ground.plan_file.flyable`
passes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from agent.kb.facts import CameraSpec, CoverageSpec, Facts, MissionSpec, PassSpec, Target
from agent.kb.safety import SafetyVolumes
from agent.kb.state import MissionState
from agent.work import work_items
from auction.model import Waypoint
from ground.plan_contents import Home, ItemNote
from ground.plan_file import PlanError, read_plan_contents
from survey.files import FileProblem
from survey.files import read_plan as read_coverage_plan
from survey.launch_sites import LaunchSite, LaunchSiteError, check_sites
from survey.plan_doc import PLAN_MEMBER
from survey.planner import CoveragePlan

COVERAGE_SUFFIXES = (".geojson", ".json")
SNIFF_BYTES = 4096
"""`pvswarm plan` writes its member before the features: it is in the first few KiB."""
HOME_SITE_NAME = "home"


@dataclass(frozen=True)
class MissionPlan:
    """The work of a mission: its items, and for a coverage plan its passes and the plan."""

    targets: tuple[Target, ...]
    coverage: CoverageSpec | None = None
    plan: CoveragePlan | None = None
    safety: SafetyVolumes = field(default_factory=SafetyVolumes)
    home: Home | None = None
    notes: tuple[ItemNote, ...] = ()
    launch_sites: tuple[LaunchSite, ...] = ()

    @property
    def sites(self) -> tuple[LaunchSite, ...]:
        """Where the drones take off and land: the plan's launch sites, else its home as the
        one site, else none (the caller's default)."""
        if self.launch_sites:
            return self.launch_sites
        if self.home is not None:
            return (LaunchSite(HOME_SITE_NAME, self.home.lat, self.home.lon),)
        return ()

    def work_points(self) -> list[tuple[float, float]]:
        """(lat, lon) of every point of the work: the points, both ends of each pass."""
        points = [(t.lat, t.lon) for t in self.targets]
        if self.coverage is not None:
            points += [(p.end_lat, p.end_lon) for p in self.coverage.passes]
        return points

    def with_sites(self, sites: tuple[LaunchSite, ...]) -> MissionPlan:
        """The work with `sites` as its launch sites (none: as it is), checked against the
        work (`survey.launch_sites.check_sites`); PlanError says which site and why."""
        chosen = sites or self.launch_sites
        try:
            check_sites(chosen, self.work_points())
        except LaunchSiteError as exc:
            raise PlanError(str(exc)) from None
        return replace(self, launch_sites=chosen)

    @property
    def refused(self) -> tuple[ItemNote, ...]:
        return tuple(n for n in self.notes if n.action == "refused")

    @property
    def has_work(self) -> bool:
        return bool(self.targets)

    @property
    def altitude_m(self) -> float | None:
        """The coverage plan's altitude (None for points, which take the mission's)."""
        return None if self.plan is None else self.plan.altitude_m

    def auction_items(self, default_alt_m: float) -> tuple[Waypoint, ...]:
        """The work as the fleet's auction sees it: points at their altitude (else
        `default_alt_m`), passes with both ends (`agent.work`)."""
        if self.coverage is None:
            return tuple(t.to_auction(default_alt_m) for t in self.targets)
        spec = MissionSpec.create("lab", "auction", 0.0, self.altitude_m or default_alt_m,
                                  self.targets, coverage=self.coverage)
        state = MissionState()
        state.merge(Facts(spec.mission_id, spec=spec))
        return tuple(work_items(state, [t.id for t in self.targets]))


def coverage_work(plan: CoveragePlan) -> MissionPlan:
    """The mission work of a coverage plan (see the module docstring)."""
    targets, passes = [], []
    for p in plan.passes:
        (lon0, lat0), (lon1, lat1) = plan.pass_ends_lonlat(p)
        targets.append(Target(p.id, lat0, lon0, p.altitude_m))
        passes.append(PassSpec(p.id, lat1, lon1, p.speed_m_s, p.heading_deg % 360.0,
                               p.capture_spacing_m, p.captures, p.band_m, p.reach_m))
    camera = plan.camera
    coverage = CoverageSpec(
        origin=plan.frame.origin, gsd_cm=plan.settings.gsd_m * 100,
        camera=CameraSpec(camera.name, camera.kind, camera.width_px, camera.height_px,
                          camera.pixel_pitch_um, camera.focal_mm, camera.exposure_ms),
        passes=tuple(passes))
    return MissionPlan(tuple(targets), coverage, plan, launch_sites=plan.launch_sites)


def is_coverage_plan(path: Path) -> bool:
    """A GeoJSON file whose start holds the coverage plan's member."""
    if path.suffix.lower() not in COVERAGE_SUFFIXES:
        return False
    try:
        with path.open("rb") as handle:
            head = handle.read(SNIFF_BYTES)
    except OSError:
        return False
    return f'"{PLAN_MEMBER}"'.encode() in head


def read_mission_plan(path: str | Path) -> MissionPlan:
    """The work of the plan file at `path`; PlanError names the file and what is wrong."""
    p = Path(path)
    if not is_coverage_plan(p):
        contents = read_plan_contents(p)
        if contents.coverage is None:
            work = MissionPlan(contents.targets)
        else:
            work = coverage_work(contents.coverage)
            spec_problem = _problem(work)
            if spec_problem:
                raise PlanError(f"{p}: the survey's passes: {spec_problem}")
        return replace(work, safety=contents.safety, home=contents.home,
                       notes=contents.notes, launch_sites=contents.launch_sites).with_sites(())
    try:
        plan = read_coverage_plan(p)
    except FileProblem as exc:
        raise PlanError(str(exc)) from None
    work = coverage_work(plan)
    spec_problem = _problem(work)
    if spec_problem:
        raise PlanError(f"{p}: {spec_problem}")
    return work


def _problem(work: MissionPlan) -> str:
    """Why the fleet would refuse these passes ('' when it would not)."""
    assert work.coverage is not None
    try:
        work.coverage.check({t.id: t for t in work.targets})
    except ValueError as exc:
        return str(exc)
    return ""
