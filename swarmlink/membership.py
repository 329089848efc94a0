"""Fleet membership from liveliness tokens: token keys and the peer table (sans-IO).

Each drone declares one token `<prefix>/<fleet>/alive/<drone>/<incarnation>/<tag>`
where `tag` is an HMAC of drone and incarnation under the fleet secret, so a
process without the secret cannot make up a peer. Operators declare none:
they are never peers. A drone may briefly have two tokens (a restarted process
while the old, frozen one's lease has not expired): the newest incarnation
wins, and a newer incarnation replacing an older one is reported as lost then
joined, because the peer's state was reset.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Literal

from swarmlink.config import SwarmLinkConfig

MembershipKind = Literal["joined", "lost"]

_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}")
_DIGITS = re.compile(r"[0-9]{1,19}")
_TAG = re.compile(r"[0-9a-f]{32}")


@dataclasses.dataclass(frozen=True, slots=True)
class MembershipEvent:
    """A drone peer became reachable ("joined") or stopped being reachable ("lost")."""

    kind: MembershipKind
    peer: str


@dataclasses.dataclass(frozen=True, slots=True)
class Token:
    drone_id: str
    incarnation: int
    tag: str


def fleet_prefix(config: SwarmLinkConfig) -> str:
    return f"{config.key_prefix}/{config.fleet_id}"


def token_key(config: SwarmLinkConfig, token: Token) -> str:
    return f"{fleet_prefix(config)}/alive/{token.drone_id}/{token.incarnation}/{token.tag}"


def token_selector(config: SwarmLinkConfig) -> str:
    return f"{fleet_prefix(config)}/alive/**"


def parse_token(config: SwarmLinkConfig, key: str) -> Token | None:
    """The token a liveliness key names, None when the key is not a well-formed token."""
    head = f"{fleet_prefix(config)}/alive/"
    if not key.startswith(head):
        return None
    parts = key[len(head):].split("/")
    if len(parts) != 3:
        return None
    drone_id, incarnation, tag = parts
    if not (_ID.fullmatch(drone_id) and _DIGITS.fullmatch(incarnation) and _TAG.fullmatch(tag)):
        return None
    return Token(drone_id, int(incarnation), tag)


class MembershipTable:
    """Drone peers currently alive, fed by token appearances and disappearances."""

    def __init__(self, self_id: str) -> None:
        self.self_id = self_id
        self._alive: dict[str, int] = {}

    @property
    def peers(self) -> frozenset[str]:
        return frozenset(self._alive)

    def appeared(self, drone_id: str, incarnation: int) -> list[MembershipEvent]:
        current = self._alive.get(drone_id)
        if drone_id == self.self_id or (current is not None and incarnation <= current):
            return []
        self._alive[drone_id] = incarnation
        if current is None:
            return [MembershipEvent("joined", drone_id)]
        return [MembershipEvent("lost", drone_id), MembershipEvent("joined", drone_id)]

    def disappeared(self, drone_id: str, incarnation: int) -> list[MembershipEvent]:
        if self._alive.get(drone_id) != incarnation:
            return []
        del self._alive[drone_id]
        return [MembershipEvent("lost", drone_id)]

    def clear(self) -> list[MembershipEvent]:
        """Every peer lost at once (this node's own links went down)."""
        events = [MembershipEvent("lost", peer) for peer in sorted(self._alive)]
        self._alive.clear()
        return events
