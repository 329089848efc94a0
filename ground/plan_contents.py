"""What a plan file holds for the fleet, beyond its waypoints: the safety volumes, the home it
was planned from, its launch sites, a coverage plan (from a QGroundControl Survey or Corridor
Scan), and a note per item that is not flown as written: `ignored` (the fleet does it its own
way, e.g. a take-off item or a region of interest) or `refused` (it asks for something the
fleet cannot fly, with the reason). Nothing with a refused item is sent unless the operator
asks to leave those items out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from agent.kb.facts import Target
from agent.kb.safety import SafetyVolumes
from survey.launch_sites import LaunchSite
from survey.planner import CoveragePlan

NoteAction = Literal["planned", "ignored", "refused"]


@dataclass(frozen=True)
class ItemNote:
    """How one item of the file is taken: `where` names it as the file does."""

    where: str
    action: NoteAction
    why: str

    def line(self) -> str:
        return f"{self.where}: {self.action}: {self.why}"


@dataclass(frozen=True)
class Home:
    """Where the plan was made from: (lat, lon) and the altitude its absolute altitudes are
    measured against (AMSL for a QGC plan, the ellipsoid's for GeoJSON)."""

    lat: float
    lon: float
    alt_m: float | None = None


@dataclass(frozen=True)
class PlanContents:
    """A plan file read for the fleet (see the module docstring)."""

    targets: tuple[Target, ...] = ()
    safety: SafetyVolumes = field(default_factory=SafetyVolumes)
    home: Home | None = None
    notes: tuple[ItemNote, ...] = ()
    coverage: CoveragePlan | None = None
    launch_sites: tuple[LaunchSite, ...] = ()

    @property
    def refused(self) -> tuple[ItemNote, ...]:
        return tuple(n for n in self.notes if n.action == "refused")

    @property
    def has_work(self) -> bool:
        return bool(self.targets) or self.coverage is not None
