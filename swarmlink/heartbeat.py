"""The heartbeat: a node's signed proof that it is alive now, and which nodes it has heard of.

A Heartbeat is an ordinary SwarmLink message (HMAC-tagged, numbered, replay-checked), sent by
every node to the whole fleet `HEARTBEATS_PER_LEASE` times per lease, and at once whenever the
node hears of a node incarnation it did not know. It is numbered in its own sequence, apart
from the node's messages, so heartbeats lost in a partition never show as a message gap.

`heard` maps every node id the sender has heard of to the newest incarnation it knows. A
heartbeat that lists the receiver's own current incarnation cannot have been recorded before
the receiver started, so it proves that the sender's incarnation lives now (see
`membership`). `seq` is the number of the sender's last message before this heartbeat: every
message up to it was sent before, so one arriving later is a recording. `lease_ms` and
`interval_ms` are the sender's own: a receiver gives up on it when nothing fresh arrived for
their sum.
"""

from __future__ import annotations

from typing import Annotated, ClassVar

import msgspec

from swarmlink.envelope import Count
from swarmlink.messages import Message

HEARTBEATS_PER_LEASE = 4
MAX_HEARD = 256
MIN_LEASE_MS = 100
MAX_LEASE_MS = 600_000
LeaseMs = Annotated[int, msgspec.Meta(ge=MIN_LEASE_MS, le=MAX_LEASE_MS)]
IntervalMs = Annotated[int, msgspec.Meta(ge=1, le=MAX_LEASE_MS)]
HeardId = Annotated[str, msgspec.Meta(max_length=64)]  # only compared, so no pattern to check


class Heartbeat(Message, frozen=True, array_like=True):
    """`member`: the sender is a drone (a fleet member); operators beat too but are no peers."""

    TYPE: ClassVar[str] = "swarmlink.heartbeat"
    VERSION: ClassVar[int] = 1

    member: bool
    seq: Count
    lease_ms: LeaseMs
    interval_ms: IntervalMs
    heard: Annotated[dict[HeardId, Count], msgspec.Meta(max_length=MAX_HEARD)]


def interval_ms(lease_ms: int) -> int:
    """How often a node with this lease beats."""
    return max(1, lease_ms // HEARTBEATS_PER_LEASE)
