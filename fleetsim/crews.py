"""The ground crews of a simulated mission: K people at each launch site swapping batteries,
S seconds a swap, the drones waiting on their pads served by their own site's crews first
come, first served (`auction.crews`: the queue the forecast and the auction time the swaps
with); and each drone's sorties as its vehicle flew them.

`SwapQueue`, `SiteCrews` and `SortieLog` are sans-IO (times are the mission's simulated seconds);
`Crews` is the launcher's side: it reads each stub's state over its control socket, queues a
drone that has landed and says it awaits a swap, and drives the stub's `swap-battery` when the
crew is done.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import structlog

from agent.messages import DroneStatus
from agent.sorties import AWAITING_SWAP
from auction.crews import CrewPool
from fleetsim.fleet import SimFleet
from mavlink_sim import control

log = structlog.get_logger(__name__)

CONTROL_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class SwapRecord:
    drone_id: str
    requested_at: float
    starts_at: float
    done_at: float
    crew: int


class SwapQueue:
    """K crews, first come first served (`auction.crews.CrewPool`): `request` a swap, `due`
    says which are done. A drone swapped is not queued again until it has `flown`: the status
    it reports lags its battery, so it still says it awaits a swap for a moment after one."""

    def __init__(self, crews: int, swap_time_s: float) -> None:
        self.swap_time_s = swap_time_s
        self._crews = CrewPool(crews, 0.0)
        self._waiting: list[tuple[str, float]] = []
        self._working: list[SwapRecord] = []
        self.done: list[SwapRecord] = []
        self._served: set[str] = set()

    def waiting_or_working(self, drone_id: str) -> bool:
        return (any(d == drone_id for d, _ in self._waiting)
                or any(r.drone_id == drone_id for r in self._working))

    def request(self, drone_id: str, at: float) -> None:
        if drone_id not in self._served and not self.waiting_or_working(drone_id):
            self._waiting.append((drone_id, at))

    def flew(self, drone_id: str) -> None:
        """The drone took off since its last swap: its next landing may ask for another."""
        self._served.discard(drone_id)

    def cancel(self, drone_id: str) -> None:
        """The drone will not be served (it died)."""
        self._served.discard(drone_id)
        self._waiting = [(d, t) for d, t in self._waiting if d != drone_id]
        self._working = [r for r in self._working if r.drone_id != drone_id]

    def due(self, now: float) -> list[SwapRecord]:
        """Start what free crews can start by `now`; the swaps finished by `now`."""
        while self._waiting and self._crews.free_at <= now:
            drone_id, at = self._waiting.pop(0)
            starts, crew = self._crews.serve(at, self.swap_time_s)
            record = SwapRecord(drone_id, at, starts, starts + self.swap_time_s, crew)
            self._working.append(record)
        finished = [r for r in self._working if r.done_at <= now]
        self._working = [r for r in self._working if r.done_at > now]
        self.done.extend(finished)
        self._served.update(r.drone_id for r in finished)
        return finished


@dataclass
class SortieLog:
    """One drone's sorties from its vehicle's state: take-offs, landings and the battery on
    landing, the time on the ground between sorties."""

    sorties: int = 0
    landing_pct: list[float] = field(default_factory=list)
    ground_time_s: float = 0.0
    _in_air: bool = False
    _landed_at: float | None = None

    def sample(self, at: float, in_air: bool, battery_pct: float) -> None:
        if in_air and not self._in_air:
            self.sorties += 1
            if self._landed_at is not None:
                self.ground_time_s += at - self._landed_at
        elif not in_air and self._in_air:
            self.landing_pct.append(battery_pct)
            self._landed_at = at
        self._in_air = in_air


class SiteCrews:
    """K crews at each launch site: a drone's swap is queued with its own site's crews
    (`site_of`: drone -> site; a drone not in it is at the one unnamed site)."""

    def __init__(self, crews: int, swap_time_s: float, site_of: Mapping[str, str]) -> None:
        self.site_of = dict(site_of)
        self.queues = {site: SwapQueue(crews, swap_time_s)
                       for site in {*self.site_of.values(), ""}}

    def queue(self, drone_id: str) -> SwapQueue:
        return self.queues[self.site_of.get(drone_id, "")]

    def request(self, drone_id: str, at: float) -> None:
        self.queue(drone_id).request(drone_id, at)

    def cancel(self, drone_id: str) -> None:
        self.queue(drone_id).cancel(drone_id)

    def flew(self, drone_id: str) -> None:
        self.queue(drone_id).flew(drone_id)

    def due(self, now: float) -> list[SwapRecord]:
        """The swaps finished by `now` at every site."""
        return [r for q in self.queues.values() for r in q.due(now)]

    @property
    def done(self) -> list[SwapRecord]:
        """Every swap done, at every site, in the order they started."""
        return sorted((r for q in self.queues.values() for r in q.done),
                      key=lambda r: (r.starts_at, r.drone_id))


class Crews:
    """The launcher's crews over the simulated fleet (see the module docstring)."""

    def __init__(self, fleet: SimFleet, crews: int, swap_time_s: float,
                 site_of: Mapping[str, str] | None = None) -> None:
        self.fleet = fleet
        self.queue = SiteCrews(crews, swap_time_s, site_of or {})
        self.logs: dict[str, SortieLog] = {d: SortieLog() for d in fleet.drones}
        self.refused: list[str] = []

    async def _state(self, drone_id: str) -> dict[str, Any] | None:
        drone = self.fleet.drones[drone_id]
        try:
            reply = await control.request(drone.control_path, {"cmd": "state"},
                                          CONTROL_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError):
            return None
        vehicles = reply.get("vehicles") if reply.get("ok") else None
        return vehicles[0] if vehicles else None

    async def tick(self, mission_s: float, statuses: dict[str, DroneStatus]) -> None:
        """Once per poll: note each vehicle's state, queue who waits, swap what is done."""
        alive = [d for d, drone in self.fleet.drones.items() if drone.alive]
        for drone_id in set(self.fleet.drones) - set(alive):
            self.queue.cancel(drone_id)
        states = await asyncio.gather(*(self._state(d) for d in alive))
        for drone_id, state in zip(alive, states, strict=True):
            if state is None:
                continue
            self.logs[drone_id].sample(mission_s, bool(state["in_air"]),
                                       float(state["battery_pct"]))
            if state["in_air"]:
                self.queue.flew(drone_id)
            status = statuses.get(drone_id)
            if (status is not None and status.state.startswith(AWAITING_SWAP)
                    and not state["in_air"] and not state["armed"]):
                self.queue.request(drone_id, mission_s)
        for record in self.queue.due(mission_s):
            await self._swap(record)

    async def _swap(self, record: SwapRecord) -> None:
        drone = self.fleet.drones[record.drone_id]
        try:
            reply = await control.request(drone.control_path, {"cmd": "swap-battery"},
                                          CONTROL_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            reply = {"ok": False, "error": str(exc)}
        if reply.get("ok"):
            log.info("battery_swapped", drone_id=record.drone_id, crew=record.crew,
                     waited_s=round(record.starts_at - record.requested_at, 1))
        else:
            self.refused.append(f"{record.drone_id}: {reply.get('error')}")
            log.warning("battery_swap_refused", drone_id=record.drone_id,
                        error=reply.get("error"))

    def summary(self) -> dict[str, Any]:
        return {
            "sorties": {d: s.sorties for d, s in self.logs.items()},
            "swaps": len(self.queue.done),
            "ground_time_s": {d: round(s.ground_time_s, 1) for d, s in self.logs.items()},
            "sortie_landing_pct_min": {d: round(min(s.landing_pct), 1) if s.landing_pct
                                       else None for d, s in self.logs.items()},
            "swap_waits_s": [round(r.starts_at - r.requested_at, 1) for r in self.queue.done],
            "swaps_refused": self.refused,
        }
