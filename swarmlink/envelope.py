"""The wire envelope and its HMAC-SHA256 seal: bytes in, a checked Envelope out (sans-IO).

A frame is `msgpack(Envelope) || HMAC-SHA256(key, msgpack(Envelope))`. The key
is derived from the fleet secret with a fixed label, so the raw secret never
keys anything else. The tag covers every envelope field (sender, fleet,
incarnation, sequence number, send time, destinations, type, version and
payload): nothing in a frame can be changed or re-aimed without the secret.

Why a fleet HMAC and not per-drone Ed25519 signatures with a roster: every
drone must hold the fleet secret on its disk anyway, so signatures would only
add protection against one captured drone impersonating another. That is
better done one layer down, where it also brings encryption: Zenoh mTLS with
one certificate per drone and an access-control rule letting each certificate
publish only under its own key (docs/zenoh-tls.json5); the receiving node
checks that a frame's key names its envelope's sender. Signatures would also
cost ~50-100 us per frame to verify in Python against ~2 us for the HMAC, and
need a roster to distribute and rotate.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
from typing import Annotated

import msgspec

FORMAT = 1
TAG_BYTES = 32
_KEY_LABEL = b"pvswarm swarmlink envelope v1"
_TOKEN_LABEL = b"pvswarm swarmlink liveliness v1"
_U63 = 2**63 - 1

ID_PATTERN = r"\A[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}\Z"
Id = Annotated[str, msgspec.Meta(pattern=ID_PATTERN)]
TypeName = Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
Count = Annotated[int, msgspec.Meta(ge=0, le=_U63)]
Seq = Annotated[int, msgspec.Meta(ge=1, le=_U63)]


class DropReason(enum.StrEnum):
    """Why an incoming frame was not delivered; each is counted in the node's metrics."""

    OVERSIZE = "oversize"
    BAD_TAG = "bad_tag"
    MALFORMED = "malformed"
    WRONG_FLEET = "wrong_fleet"
    SENDER_MISMATCH = "sender_mismatch"
    OWN_ID = "own_id"
    STALE = "stale"
    OLD_INCARNATION = "old_incarnation"
    DUPLICATE = "duplicate"
    UNKNOWN_TYPE = "unknown_type"
    BAD_VERSION = "bad_version"
    INVALID = "invalid"
    UNVERIFIED = "unverified"  # its sender's incarnation has not proven it is alive now
    INTERNAL = "internal_error"
    OVERLOAD = "overload"  # arrived faster than the node could read; dropped unread


class Rejected(Exception):
    """An incoming frame fails a check; `reason` says which, `type_name` if known."""

    def __init__(self, reason: DropReason, detail: str = "", type_name: str = "?") -> None:
        super().__init__(f"{reason}: {detail}" if detail else str(reason))
        self.reason = reason
        self.detail = detail
        self.type_name = type_name


class Envelope(msgspec.Struct, frozen=True, array_like=True):
    """One message on the wire; `to` None means every node of the fleet."""

    format: int
    fleet: Id
    sender: Id
    incarnation: Count
    seq: Seq
    sent_at: float
    to: Annotated[tuple[Id, ...], msgspec.Meta(max_length=4096)] | None
    type: TypeName
    version: Count
    payload: bytes


def derive_key(fleet_secret: bytes, label: bytes = _KEY_LABEL) -> bytes:
    return hmac.digest(fleet_secret, label, hashlib.sha256)


class FrameCodec:
    """Seals envelopes into frames and opens frames back into authenticated envelopes."""

    def __init__(self, fleet_secret: bytes, max_payload: int) -> None:
        self._key = derive_key(fleet_secret)
        self._token_key = derive_key(fleet_secret, _TOKEN_LABEL)
        self.max_payload = max_payload
        self.max_frame = max_payload + 4096 + TAG_BYTES
        self._encoder = msgspec.msgpack.Encoder()
        self._decoder = msgspec.msgpack.Decoder(Envelope)

    def seal(self, envelope: Envelope) -> bytes:
        body = self._encoder.encode(envelope)
        return body + hmac.digest(self._key, body, hashlib.sha256)

    def open(self, frame: bytes) -> Envelope:
        """Authenticate and parse a frame, raising Rejected; later checks belong to the caller."""
        if len(frame) > self.max_frame:
            raise Rejected(DropReason.OVERSIZE, f"{len(frame)} byte frame")
        if len(frame) <= TAG_BYTES:
            raise Rejected(DropReason.MALFORMED, "frame shorter than its tag")
        body, tag = frame[:-TAG_BYTES], frame[-TAG_BYTES:]
        if not hmac.compare_digest(hmac.digest(self._key, body, hashlib.sha256), tag):
            raise Rejected(DropReason.BAD_TAG)
        try:
            envelope = self._decoder.decode(body)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise Rejected(DropReason.MALFORMED, str(exc)) from None
        if envelope.format != FORMAT:
            raise Rejected(DropReason.MALFORMED, f"envelope format {envelope.format}")
        if len(envelope.payload) > self.max_payload:
            raise Rejected(DropReason.OVERSIZE, f"{len(envelope.payload)} byte payload",
                           envelope.type)
        return envelope

    def token_tag(self, drone_id: str, incarnation: int) -> str:
        """A hex tag showing a liveliness token was made by a holder of the fleet secret.

        It is the same for the whole incarnation, so anyone who sees the token can copy it:
        a token is a hint, and membership rests on heartbeats (see `membership`).
        """
        text = f"{drone_id}/{incarnation}".encode()
        return hmac.digest(self._token_key, text, hashlib.sha256)[:16].hex()

    def token_ok(self, drone_id: str, incarnation: int, tag: str) -> bool:
        return hmac.compare_digest(self.token_tag(drone_id, incarnation), tag)
