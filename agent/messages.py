"""The agent's SwarmLink messages: mission commands, shared facts, status and anti-entropy.

Who sends what:
- `MissionStart`, `MissionAbort`: the operator (`ground/operator_link.py`, from `pvswarm
  mission start|abort`), to every drone; handled by `agent/sync.py` (start) and the
  executor (abort, wired in `agent/runtime.py`).
- `BatterySwapped`: the operator (`pvswarm mission swapped DRONE`), to every drone: the crew
  put a fresh battery in that drone; its executor (wired in `agent/runtime.py`) flies on,
  as when its battery reading says so.
- `FactsUpdate`: a drone, to every peer, with the facts its own events produced
  (captures accepted or rejected, assignments it converged on, its retirement); sent and
  handled by `agent/sync.py`.
- `DroneStatus`: every drone, about once a second (`agent/presence.py`); read by `pvswarm
  mission status`, the fleet simulation and peers' fleet views (`agent/fleet.py`).
- `RejectThumbnail`: a drone, to every node, once per rejected capture (rate-limited): a
  small JPEG of it for the operator's live view (`pvswarm mission watch`); drones ignore it.
- `StateDigest` / `FactsRequest` / `FactsReply`: anti-entropy between drones, so two
  knowledge bases that diverged (missed message, restart, partition) converge again;
  all in `agent/sync.py`.
The auction's own messages are in `auction/messages.py`.
"""

from __future__ import annotations

from typing import Annotated

import msgspec

from agent.kb.facts import Facts, Id, Latitude, Longitude, MissionSpec
from swarmlink.messages import Message


class MissionStart(Message, frozen=True):
    TYPE = "mission.start"
    VERSION = 1
    spec: MissionSpec

    def check(self) -> None:
        self.spec.check()


class MissionAbort(Message, frozen=True):
    TYPE = "mission.abort"
    VERSION = 1
    mission_id: str
    reason: str = "operator abort"


class BatterySwapped(Message, frozen=True):
    TYPE = "mission.battery_swapped"
    VERSION = 1
    drone_id: Annotated[str, msgspec.Meta(min_length=1, max_length=64)]


class FactsUpdate(Message, frozen=True):
    TYPE = "mission.facts"
    VERSION = 1
    facts: Facts

    def check(self) -> None:
        self.facts.check()


class DroneStatus(Message, frozen=True):
    """What a drone is doing now; positions are WGS84, altitude relative to home.

    `stranded` counts remaining work no live drone can take (its `state` says why and what
    would unblock it). `heading_deg` (compass, None: unknown) and `work` (the waypoint or pass
    it works on or heads for next, empty: none). On a coverage plan `frames_shot` and
    `frames_left` count the captures the drone has shot and still has to shoot on its passes
    (`inspected` and `assigned` count passes). With battery swaps, `sortie` is the sortie it
    flies (or last flew), `sorties` how many its route needs in all (`agent.sorties`) and
    `next_swap_s` the vehicle seconds until it lands for its next swap (None: no swap ahead).
    Fields added later carry defaults, so older senders still decode.
    """

    TYPE = "mission.status"
    VERSION = 1
    drone_id: str
    incarnation: int
    mission_id: str
    state: str
    battery_pct: float
    lat: float
    lon: float
    rel_alt_m: float
    in_air: bool
    assigned: int
    inspected: int
    rejected: int
    distance_m: float
    digest: str
    sent_at: float
    stranded: int = 0
    heading_deg: Annotated[float, msgspec.Meta(ge=0.0, le=360.0)] | None = None
    work: Annotated[str, msgspec.Meta(max_length=64)] = ""
    frames_shot: int = 0
    frames_left: int = 0
    sortie: int = 0
    sorties: int = 0
    next_swap_s: float | None = None

    def state_line(self) -> str:
        """The state, with when the next battery swap is due."""
        if self.next_swap_s is None:
            return self.state
        return f"{self.state}; next swap in {self.next_swap_s / 60:.1f} min"


THUMBNAIL_MAX_BYTES = 12 * 1024
JPEG_MAGIC = b"\xff\xd8\xff"


class RejectThumbnail(Message, frozen=True):
    """A downscaled JPEG (a few KB) of a capture that failed the quality check, so an operator
    can see why without fetching the frame from the drone."""

    TYPE = "mission.reject_thumbnail"
    VERSION = 1
    mission_id: Id
    capture_id: Id
    waypoint_id: Id
    lat: Latitude
    lon: Longitude
    reasons: Annotated[tuple[Annotated[str, msgspec.Meta(max_length=200)], ...],
                       msgspec.Meta(max_length=8)]
    jpeg: Annotated[bytes, msgspec.Meta(max_length=THUMBNAIL_MAX_BYTES)]

    def check(self) -> None:
        if not self.jpeg.startswith(JPEG_MAGIC):
            raise ValueError("thumbnail is not a JPEG")


class StateDigest(Message, frozen=True):
    TYPE = "mission.digest"
    VERSION = 1
    mission_id: str
    issued_at: float
    digest: str
    buckets: dict[str, str]


class FactsRequest(Message, frozen=True):
    TYPE = "mission.facts_request"
    VERSION = 1
    mission_id: str
    buckets: Annotated[list[str], msgspec.Meta(max_length=64)]


class FactsReply(Message, frozen=True):
    TYPE = "mission.facts_reply"
    VERSION = 1
    facts: Facts

    def check(self) -> None:
        self.facts.check()


AGENT_MESSAGES: tuple[type[Message], ...] = (
    MissionStart, MissionAbort, FactsUpdate, DroneStatus, StateDigest, FactsRequest, FactsReply,
    RejectThumbnail, BatterySwapped,
)
