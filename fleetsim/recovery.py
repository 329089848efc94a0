"""How long a killed drone's work waited: from the kill until every row it still had is done or
assigned to a drone that is not dead, read from the launcher's replica of the mission state at
every change. A re-auction of something else (a rejected capture elsewhere) does not count;
the conservative policy's grace is part of the wait and is reported beside it.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

from agent.kb.state import MissionState


@dataclass
class Recovery:
    drone_id: str
    killed_at: float
    rows: frozenset[str]
    recovered_at: float | None = None

    @property
    def latency_s(self) -> float | None:
        return None if self.recovered_at is None else self.recovered_at - self.killed_at


class RecoveryWatch:
    """One `Recovery` per killed drone; `observe` after every change of the replica."""

    def __init__(self, max_attempts: int) -> None:
        self.max_attempts = max_attempts
        self.kills: dict[str, Recovery] = {}

    def killed(self, drone_id: str, at: float, state: MissionState) -> None:
        rows = frozenset(state.route_of(drone_id, self.max_attempts))
        self.kills[drone_id] = Recovery(drone_id, at, rows, None if rows else at)

    def observe(self, state: MissionState, dead: Collection[str], at: float) -> None:
        for r in self.kills.values():
            if r.recovered_at is None and all(
                state.is_done(w, self.max_attempts)
                or ((a := state.assignment(w)) is not None and a.drone_id not in dead)
                for w in r.rows
            ):
                r.recovered_at = at

    def latencies(self) -> dict[str, float]:
        return {d: round(r.latency_s, 3) for d, r in self.kills.items() if r.latency_s is not None}
