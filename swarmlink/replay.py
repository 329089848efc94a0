"""Per-sender freshness: accept each (incarnation, seq) once and in order, reject replays (sans-IO).

Why incarnation + sequence + send-time window:

* Every node numbers its frames 1, 2, 3, ... within an *incarnation*, a number
  fixed when the node starts (by default the sender's wall clock in
  microseconds, so a restarted sender gets a larger one; a persisted counter
  can be configured instead). A receiver keeps, per sender, the incarnation
  and the highest sequence number it accepted. A frame from an older
  incarnation, or with a sequence number not above the highest, is a replay
  or a duplicate and is dropped; a newer incarnation resets the state, which
  is how a restarted sender is accepted at once although its numbers restart.
* A receiver that has never heard from a sender (it just started, or forgot
  the sender) cannot tell a replay from a first message. The send-time window
  (`staleness_s`, default 30 s) bounds that gap: a frame sent longer ago than
  the window, or further in the future than it, is dropped. So a captured
  frame can be replayed at most to a receiver that never saw the original,
  and only within the window.
* A sender silent for longer than the window is forgotten: anything it sent
  before is already stale, and a sender whose clock went backwards across a
  restart (smaller incarnation) is accepted again after that silence instead
  of being muted for ever.
* That gap is closed one layer up (`core`, `membership`): a receiver takes from a
  sender it has not yet verified only frames sent after the receiver started,
  and a sender's verifying heartbeat carries the number of its last message, to
  which the receiver raises that sender's floor (`raise_floor`). A recording
  played to a restarted receiver is therefore refused, whether the sender is
  dead (`unverified`) or alive (`duplicate`).
Sequence numbers above the expected one are accepted and the gap is counted:
with reliable Zenoh links it only happens when frames were lost in a
partition or before this receiver subscribed. A sender numbers its heartbeats
apart from its messages; each numbering is checked here as its own stream.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Hashable

from swarmlink.envelope import DropReason, Rejected


@dataclasses.dataclass(slots=True)
class _SenderState:
    incarnation: int
    last_seq: int
    newest_sent_at: float


class ReplayGuard:
    """Decides, frame by frame, whether an authenticated frame is fresh."""

    def __init__(self, staleness_s: float) -> None:
        self.staleness_s = staleness_s
        self._senders: dict[Hashable, _SenderState] = {}

    def admit(
        self, sender: Hashable, incarnation: int, seq: int, sent_at: float, now: float
    ) -> int:
        """Accept the frame and return how many frames were skipped before it, or raise Rejected."""
        if not math.isfinite(sent_at) or abs(now - sent_at) > self.staleness_s:
            raise Rejected(DropReason.STALE, f"sent {now - sent_at:.1f} s ago")
        state = self._senders.get(sender)
        if state is None or now - state.newest_sent_at > self.staleness_s:
            self._senders[sender] = _SenderState(incarnation, seq, sent_at)
            return 0
        if incarnation < state.incarnation:
            raise Rejected(DropReason.OLD_INCARNATION, f"{incarnation} < {state.incarnation}")
        if incarnation > state.incarnation:
            state.incarnation, state.last_seq = incarnation, seq
            state.newest_sent_at = max(state.newest_sent_at, sent_at)
            return 0
        if seq <= state.last_seq:
            raise Rejected(DropReason.DUPLICATE, f"seq {seq} <= {state.last_seq}")
        skipped = seq - state.last_seq - 1
        state.last_seq = seq
        state.newest_sent_at = max(state.newest_sent_at, sent_at)
        return skipped

    def raise_floor(self, sender: Hashable, incarnation: int, seq: int, now: float) -> int:
        """Refuse from now on `sender`'s frames up to `seq` (it says it sent those already).

        Returns how many frames of that incarnation this raises the floor past, i.e. were
        sent to this receiver and never arrived (0 on first contact or a new incarnation).
        """
        state = self._senders.get(sender)
        if state is None or incarnation > state.incarnation:
            self._senders[sender] = _SenderState(incarnation, seq, now)
            return 0
        if incarnation < state.incarnation or seq <= state.last_seq:
            return 0
        skipped = seq - state.last_seq
        state.last_seq = seq
        return skipped

    def position(self, sender: Hashable) -> tuple[int, int] | None:
        """(incarnation, last accepted seq) for `sender`'s stream, None if unknown."""
        state = self._senders.get(sender)
        return None if state is None else (state.incarnation, state.last_seq)
