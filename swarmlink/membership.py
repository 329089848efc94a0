"""Fleet membership from authenticated, fresh evidence; liveliness tokens are hints (sans-IO).

Why evidence and not tokens: a liveliness token's key is visible to every Zenoh peer, so a
process without the fleet secret can copy it and keep declaring it after the drone died (its
tag, an HMAC of drone and incarnation, proves only that a secret holder made it once). So:

* A node's incarnation is *verified* here by a heartbeat of that incarnation that lists this
  node's own current incarnation (`Heartbeat.heard`). Such a heartbeat was sent after this
  node started: no recording can contain it. A node sends a heartbeat at once when it hears
  of an incarnation it did not know, before anything else, so a live peer is verified within
  a round trip. (What this means for messages, rather than membership, is in `core`.)
* A verified drone is a peer while fresh frames of its incarnation keep arriving (every
  frame counts: the replay guard has already refused anything seen before). It is lost when
  none arrived for its announced lease plus one heartbeat interval, or at once when its
  token disappears (a killed process's link closes: milliseconds on a LAN). A copied token
  therefore keeps a dead drone a peer for at most the lease plus one heartbeat.
* A token appearing makes this node hear of its incarnation (answering with a heartbeat) and,
  for a known drone that is not a peer, send a heartbeat so it comes back fast after a
  partition. Nothing else: tokens never make anyone alive.

Operators beat too (their incarnation must be verified for their commands to be delivered),
but declare no token and are never peers. A verified incarnation replacing an older one of a
peer is reported as lost then joined, because the peer's state was reset.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Literal

from swarmlink.config import SwarmLinkConfig
from swarmlink.heartbeat import MAX_HEARD, Heartbeat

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


@dataclasses.dataclass(slots=True)
class _Known:
    """What this node knows of one other node (drone or operator)."""

    incarnation: int
    heard_at: float
    verified: int = -1
    member: bool = False
    grace_s: float = 0.0
    evidence_at: float = -math.inf
    alive: int | None = None  # the incarnation that is a peer now
    nudged_at: float = -math.inf


class Membership:
    """Who is alive, fed with heartbeats, fresh frames, token changes and the time.

    Times are monotonic seconds from the transport; `forget_s` is how long a node that sends
    nothing is remembered (the replay window: anything older is refused as stale anyway).
    """

    def __init__(
        self, self_id: str, incarnation: int, *, forget_s: float, nudge_s: float
    ) -> None:
        self.self_id = self_id
        self.incarnation = incarnation
        self._forget_s = forget_s
        self._nudge_s = nudge_s
        self._known: dict[str, _Known] = {}

    @property
    def peers(self) -> frozenset[str]:
        return frozenset(node_id for node_id, k in self._known.items() if k.alive is not None)

    def heard_of(self, node_id: str, incarnation: int, now: float) -> bool:
        """Note that `node_id` runs `incarnation`; True when that is news (answer with a beat)."""
        if node_id == self.self_id:
            return False
        known = self._known.get(node_id)
        if known is None:
            self._known[node_id] = _Known(incarnation, now)
            return True
        known.heard_at = max(known.heard_at, now)
        if incarnation <= known.incarnation:
            return False
        known.incarnation = incarnation
        return True

    def is_verified(self, node_id: str, incarnation: int) -> bool:
        known = self._known.get(node_id)
        return known is not None and known.verified == incarnation

    def verify(self, sender: str, incarnation: int, beat: Heartbeat) -> bool:
        """An authentic, fresh heartbeat of `sender`'s `incarnation` (`heard_of` it first).

        True when that incarnation is verified here, by this heartbeat or an earlier one.
        """
        known = self._known.get(sender)
        if known is None or incarnation < known.verified:
            return False
        if incarnation > known.verified:
            if beat.heard.get(self.self_id) != self.incarnation:
                return False  # it may be a recording: wait for one that names this incarnation
            known.verified = incarnation
        known.member = beat.member
        known.grace_s = (beat.lease_ms + beat.interval_ms) / 1000
        return True

    def touch(self, sender: str, incarnation: int, now: float) -> bool:
        """A fresh frame arrived (on a transport thread): it keeps a verified peer alive.

        True when delivering it will change membership (`evidence` has events to give).
        """
        known = self._known.get(sender)
        if known is None or known.verified != incarnation:
            return False
        known.evidence_at = max(known.evidence_at, now)
        known.heard_at = max(known.heard_at, now)
        return known.member and known.alive != incarnation

    def evidence(self, sender: str, incarnation: int, now: float) -> list[MembershipEvent]:
        """A fresh frame of `sender` is being delivered: alive again if it is a lost member."""
        self.touch(sender, incarnation, now)
        known = self._known.get(sender)
        if known is None or known.verified != incarnation or not known.member:
            return []
        if known.alive == incarnation:
            return []
        events = [MembershipEvent("lost", sender)] if known.alive is not None else []
        known.alive = incarnation
        events.append(MembershipEvent("joined", sender))
        return events

    def token_appeared(self, drone_id: str, incarnation: int, now: float) -> bool:
        """A valid-looking token appeared; True when this node should send a heartbeat now."""
        news = self.heard_of(drone_id, incarnation, now)
        known = self._known.get(drone_id)
        if known is None or not (news or (
                known.alive is None and now - known.nudged_at >= self._nudge_s)):
            return False
        known.nudged_at = now
        return True

    def token_gone(self, drone_id: str, incarnation: int) -> list[MembershipEvent]:
        """The token of a peer's live incarnation disappeared: its link closed."""
        known = self._known.get(drone_id)
        if known is None or known.alive != incarnation:
            return []
        known.alive = None
        return [MembershipEvent("lost", drone_id)]

    def expire(self, now: float) -> list[MembershipEvent]:
        """Peers with no fresh frame for their lease plus one heartbeat interval are lost."""
        events: list[MembershipEvent] = []
        for node_id in sorted(self._known):
            known = self._known[node_id]
            if known.alive is not None and now > known.evidence_at + known.grace_s:
                known.alive = None
                events.append(MembershipEvent("lost", node_id))
        return events

    def postpone(self, seconds: float) -> None:
        """Give every peer `seconds` more: nothing could have arrived meanwhile (a stall)."""
        for known in self._known.values():
            if known.alive is not None:
                known.evidence_at += seconds

    def next_expiry(self) -> float:
        """When `expire` may next have something to do (inf: no peer)."""
        return min((k.evidence_at + k.grace_s for k in self._known.values()
                    if k.alive is not None), default=math.inf)

    def clear(self) -> list[MembershipEvent]:
        """Every peer lost at once (this node's own links went down)."""
        events = []
        for node_id in sorted(self._known):
            if self._known[node_id].alive is not None:
                self._known[node_id].alive = None
                events.append(MembershipEvent("lost", node_id))
        return events

    def heard(self, now: float) -> dict[str, int]:
        """What this node's heartbeat lists: peers first, then the most recently heard.

        Nodes not heard of for `forget_s` are forgotten (they must be verified again).
        """
        for node_id in [n for n, k in self._known.items()
                        if k.alive is None and now - k.heard_at > self._forget_s]:
            del self._known[node_id]
        ranked = sorted(self._known.items(),
                        key=lambda item: (item[1].alive is None, -item[1].heard_at))
        return {node_id: known.incarnation for node_id, known in ranked[:MAX_HEARD]}
