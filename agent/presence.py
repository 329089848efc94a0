"""What this drone tells the fleet about itself: that its current incarnation takes part in each
mission (a DroneFact, once per mission), and what it is doing (a DroneStatus about once a
simulated second: state, position, battery, progress, knowledge-base digest, stranded work).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable

from agent.executor import MissionExecutor
from agent.kb.facts import DroneFact, Facts
from agent.kb.store import KnowledgeBase
from agent.messages import DroneStatus
from agent.sync import MissionSync
from agent.track import TrackRecorder
from agent.vehicle import Vehicle
from swarmlink import SwarmLinkClient

STATUS_INTERVAL_S = 1.0  # in simulated seconds, but never faster than MIN_STATUS_WALL_S
MIN_STATUS_WALL_S = 0.2
STATUSES_PER_PEER_S = 40.0
"""The most statuses of the whole fleet each drone receives per wall second: with more than 7
peers every drone reports less often, so what a drone spends on its peers' statuses stays
bounded as the fleet grows (20 drones at 10x: every 0.5 s, not 0.2 s)."""


def status_interval_s(time_scale: float, peers: int) -> float:
    """Wall seconds between two statuses of a drone with `peers` drone peers."""
    return max(MIN_STATUS_WALL_S, STATUS_INTERVAL_S / time_scale,
               (peers + 1) / STATUSES_PER_PEER_S)


class Presence:
    """The two announcements; `run_incarnation()` and `run_status()` run until cancelled."""

    def __init__(self, *, drone_id: str, incarnation: int, client: SwarmLinkClient,
                 kb: KnowledgeBase, sync: MissionSync, vehicle: Vehicle,
                 executor: MissionExecutor, track: TrackRecorder,
                 state_text: Callable[[], str], stranded: Callable[[], int],
                 time_scale: float = 1.0) -> None:
        self.drone_id, self.incarnation = drone_id, incarnation
        self.client, self.kb, self.sync = client, kb, sync
        self.vehicle, self.executor, self.track = vehicle, executor, track
        self.state_text, self.stranded = state_text, stranded
        self.time_scale = time_scale
        self._mission_arrived = asyncio.Event()
        kb.on_change(lambda new: self._mission_arrived.set() if new.spec else None)

    async def run_incarnation(self) -> None:
        """Tell the fleet, for each mission, that this incarnation of the drone takes part."""
        while True:
            state = self.kb.state
            if state.spec is not None and state.incarnation(self.drone_id) < self.incarnation:
                await self.sync.publish(Facts(
                    state.mission_id, drones=(DroneFact(self.drone_id, self.incarnation),)))
            await self._mission_arrived.wait()
            self._mission_arrived.clear()

    def status(self) -> DroneStatus:
        t, executor, state = self.vehicle.telemetry, self.executor, self.kb.state
        route = executor.route()
        sortie, sorties, next_swap_s = executor.sortie_outlook()
        return DroneStatus(
            drone_id=self.drone_id, incarnation=self.incarnation,
            mission_id=state.mission_id, state=self.state_text(),
            battery_pct=_finite(t.battery_pct), lat=_finite(t.lat), lon=_finite(t.lon),
            rel_alt_m=_finite(t.rel_alt_m), in_air=t.in_air,
            assigned=len(route), inspected=executor.inspected,
            rejected=executor.rejected, distance_m=self.track.distance_m,
            digest=state.digest() if state.spec else "", sent_at=time.time(),
            stranded=self.stranded(),
            heading_deg=t.heading_deg % 360.0 if math.isfinite(t.heading_deg) else None,
            work=route[0] if route else "", frames_shot=executor.frames_shot,
            frames_left=executor.frames_left() if state.passes else 0,
            sortie=sortie, sorties=sorties, next_swap_s=next_swap_s,
        )

    async def run_status(self) -> None:
        while True:
            with contextlib.suppress(ValueError, RuntimeError):
                self.client.forward(DroneStatus, self.status())
            await asyncio.sleep(status_interval_s(self.time_scale, len(self.client.peers)))


def _finite(value: float) -> float:
    return value if math.isfinite(value) else 0.0
