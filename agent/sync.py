"""Keeps a knowledge base in step with the fleet's: facts broadcast as they happen, plus
anti-entropy (digest first, then only the buckets that differ) to repair whatever was missed.

Every drone announces its state digest periodically and to each peer that joins; a node
that sees a different digest asks that peer for the differing buckets. The merge is a
join (agent/kb/state.py), so repeated or crossed replies are harmless, and two nodes that
can talk end with equal digests.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Iterator

import msgspec
import structlog

from agent.kb.facts import FACT_KINDS, Facts
from agent.kb.state import BUCKET_NAMES, MissionState
from agent.kb.store import KnowledgeBase
from agent.messages import FactsReply, FactsRequest, FactsUpdate, MissionStart, StateDigest
from swarmlink import MembershipEvent, SwarmLinkClient

log = structlog.get_logger(__name__)

FACTS_PER_MESSAGE = 150
SPEC_BUCKET = "spec"
REQUEST_BACKOFF_S = 1.0
"""A node asks one peer at most this often (wall seconds), whichever peers' digests differ:
each peer announces its digest to all, so any one of them can repair what is missing, and
a fleet of N drones sends at most N requests a second, not N x (N - 1) (20 drones asked
each other for a gigabyte of replies in a few minutes while facts were in flight)."""


def split_facts(facts: Facts, per_message: int = FACTS_PER_MESSAGE) -> Iterator[Facts]:
    """Cut a batch into messages of at most `per_message` facts (the spec travels first)."""
    items = [(kind, fact) for kind in FACT_KINDS for fact in facts.of_kind(kind)]
    if facts.spec is not None:
        yield Facts(mission_id=facts.mission_id, spec=facts.spec)
    for start in range(0, len(items), per_message):
        chunk: dict[str, list[msgspec.Struct]] = {kind: [] for kind in FACT_KINDS}
        for kind, fact in items[start:start + per_message]:
            chunk[kind].append(fact)
        fields: dict[str, object] = {k: tuple(v) for k, v in chunk.items()}
        fields["coverage"] = fields["coverage"] or msgspec.UNSET
        yield msgspec.structs.replace(Facts(mission_id=facts.mission_id), **fields)


def buckets_to_ask(state: MissionState, digest: StateDigest) -> list[str]:
    """The buckets to ask a peer for on its digest: those that differ from ours; for a
    mission we lack, every bucket and the spec (none when ours is the newer mission)."""
    if digest.mission_id != state.mission_id:
        spec = state.spec
        if spec is not None and (digest.issued_at, digest.mission_id) < (spec.issued_at,
                                                                        spec.mission_id):
            return []  # theirs is older: they will ask us
        return [*sorted(digest.buckets), SPEC_BUCKET]
    mine = state.bucket_digests()
    return sorted(b for b, d in digest.buckets.items() if mine.get(b) != d)


def reply_facts(state: MissionState, buckets: list[str]) -> Facts:
    """What a request for `buckets` of our mission gets. The spec (76 KB for a 50 ha plan)
    goes only to a peer that lacks the mission: one that names the spec, or (as drones did
    before the spec was named) every bucket. A peer of the same mission has the same spec,
    so a differing meta bucket (an auction record, a drone's incarnation) costs only those."""
    facts = state.facts(buckets)
    if SPEC_BUCKET in buckets or set(BUCKET_NAMES) <= set(buckets):
        return facts
    return msgspec.structs.replace(facts, spec=None)


class MissionSync:
    """The knowledge-base behaviour of one node (drone or operator) over SwarmLink.

    `serve=False` makes a listener: it merges what it hears and asks peers for what it
    lacks, but never announces its digest or answers requests.
    """

    def __init__(self, client: SwarmLinkClient, kb: KnowledgeBase, *,
                 digest_interval_s: float = 2.0, serve: bool = True) -> None:
        self.client = client
        self.kb = kb
        self.serve = serve
        self.digest_interval_s = digest_interval_s
        self._asked_at = -math.inf
        self._task: asyncio.Task[None] | None = None
        self._log = log.bind(drone_id=client.self_id)
        client.register(MissionStart, self._on_mission_start)
        client.register(FactsUpdate, self._on_facts)
        client.register(FactsReply, self._on_facts)
        client.register(StateDigest, self._on_digest)
        client.register(FactsRequest, self._on_request)
        client.on_membership(self._on_membership)

    async def start(self) -> None:
        self._task = asyncio.create_task(self._announce_forever(), name="mission-sync-digest")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    async def publish(self, facts: Facts) -> Facts:
        """Store this node's own new facts, then tell every peer; returns what was new."""
        new = await self.kb.apply(facts)
        if not new.is_empty():
            self._send(FactsUpdate, new, None)
        return new

    # -- handlers ---------------------------------------------------------------------------

    async def _on_mission_start(self, msg: MissionStart, sender: str) -> None:
        new = await self.kb.apply(Facts(mission_id=msg.spec.mission_id, spec=msg.spec))
        if new.spec is not None:
            self._log.info("mission_received", mission_id=msg.spec.mission_id, sender=sender,
                           waypoints=len(msg.spec.waypoints))

    async def _on_facts(self, msg: FactsUpdate | FactsReply, sender: str) -> None:
        await self.kb.apply(msg.facts)

    def _on_digest(self, msg: StateDigest, sender: str) -> None:
        state = self.kb.state
        if msg.digest == state.digest() and msg.mission_id == state.mission_id:
            return
        now = time.monotonic()
        if now - self._asked_at < REQUEST_BACKOFF_S:
            return
        wanted = buckets_to_ask(state, msg)
        if wanted:
            self._asked_at = now
            self.client.forward(FactsRequest, FactsRequest(msg.mission_id, wanted[:64]), [sender])

    def _on_request(self, msg: FactsRequest, sender: str) -> None:
        if not self.serve or msg.mission_id != self.kb.state.mission_id:
            return
        self._send(FactsReply, reply_facts(self.kb.state, msg.buckets), [sender])

    def _on_membership(self, event: MembershipEvent) -> None:
        if event.kind == "joined":
            self._announce([event.peer])

    # -- sending ----------------------------------------------------------------------------

    def _send(self, msg_type: type[FactsUpdate] | type[FactsReply], facts: Facts,
              peers: list[str] | None) -> None:
        for chunk in split_facts(facts):
            try:
                self.client.forward(msg_type, msg_type(facts=chunk), peers)
            except (ValueError, RuntimeError) as exc:
                self._log.error("facts_not_sent", error=str(exc))

    def _announce(self, peers: list[str] | None) -> None:
        state = self.kb.state
        if state.spec is None or not self.serve:
            return
        digest = StateDigest(
            state.mission_id, state.spec.issued_at, state.digest(), state.bucket_digests()
        )
        try:
            self.client.forward(StateDigest, digest, peers)
        except (ValueError, RuntimeError) as exc:
            self._log.warning("digest_not_sent", error=str(exc))

    async def _announce_forever(self) -> None:
        while True:
            self._announce(None)
            await asyncio.sleep(self.digest_interval_s)
