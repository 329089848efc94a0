"""Typed inter-agent messages: each is a msgspec Struct with a stable type name and version."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import msgspec


class Message(msgspec.Struct, frozen=True, kw_only=True):
    """Base of every message a behaviour sends through SwarmLink.

    Subclasses set `TYPE` (stable dotted name, e.g. "auction.bid") and `VERSION`
    (bumped on any incompatible change) and declare typed fields; msgspec
    validates types and `msgspec.Meta` constraints on decode, and `check()` adds
    semantic checks that types cannot express.
    """

    TYPE: ClassVar[str]
    VERSION: ClassVar[int] = 1

    def check(self) -> None:
        """Raise ValueError when the decoded message is semantically invalid."""


M = TypeVar("M", bound=Message)


class UnknownMessageType(LookupError):
    """A message type (name, version) that this process has not registered."""


class MessageRegistry:
    """The message types one node can decode, keyed by (type name, version)."""

    def __init__(self) -> None:
        self._types: dict[tuple[str, int], type[Message]] = {}
        self._decoders: dict[type[Message], msgspec.msgpack.Decoder[Any]] = {}
        self._encoder = msgspec.msgpack.Encoder()

    def add(self, msg_type: type[Message]) -> None:
        """Register `msg_type`; registering the same class twice is a no-op."""
        name = getattr(msg_type, "TYPE", None)
        if not isinstance(name, str) or not name:
            raise TypeError(f"{msg_type.__name__} has no TYPE name")
        key = (name, msg_type.VERSION)
        existing = self._types.get(key)
        if existing is not None and existing is not msg_type:
            raise TypeError(f"message type {key} already registered by {existing.__name__}")
        self._types[key] = msg_type
        self._decoders.setdefault(msg_type, msgspec.msgpack.Decoder(msg_type))

    def lookup(self, name: str, version: int) -> type[Message]:
        try:
            return self._types[(name, version)]
        except KeyError:
            raise UnknownMessageType(f"{name} v{version}") from None

    def __contains__(self, key: tuple[str, int]) -> bool:
        return key in self._types

    def encode(self, msg: Message) -> bytes:
        return self._encoder.encode(msg)

    def decode(self, name: str, version: int, payload: bytes) -> Message:
        """Decode and validate a payload; raises UnknownMessageType, msgspec or ValueError."""
        msg_type = self.lookup(name, version)
        msg: Message = self._decoders[msg_type].decode(payload)
        msg.check()
        return msg
