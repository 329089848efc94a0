"""Typed inter-agent messages: each is a msgspec Struct with a stable type name and version."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, TypeVar

import msgspec
import msgspec.inspect as mi


class Message(msgspec.Struct, frozen=True, kw_only=True):
    """Base of every message a behaviour sends through SwarmLink.

    Subclasses set `TYPE` (stable dotted name, e.g. "auction.bid") and `VERSION`
    (bumped on any incompatible change) and declare typed fields; msgspec
    validates types and `msgspec.Meta` constraints on decode, SwarmLink rejects
    NaN and infinities in any float field, and `check()` adds semantic checks
    that types cannot express.
    """

    TYPE: ClassVar[str]
    VERSION: ClassVar[int] = 1

    def check(self) -> None:
        """Raise ValueError when the decoded message is semantically invalid."""


M = TypeVar("M", bound=Message)


class UnknownMessageType(LookupError):
    """A message type (name, version) that this process has not registered."""


class MessageRegistry:
    """The message types one node can encode and decode, keyed by (type name, version)."""

    def __init__(self) -> None:
        self._types: dict[tuple[str, int], type[Message]] = {}
        self._decoders: dict[type[Message], msgspec.msgpack.Decoder[Any]] = {}
        self._may_hold_floats: dict[type[Message], bool] = {}
        self._names: set[str] = set()
        self._encoder = msgspec.msgpack.Encoder()

    def add(self, msg_type: type[Message]) -> None:
        """Register `msg_type`; registering the same class twice is a no-op."""
        key = type_key(msg_type)
        existing = self._types.get(key)
        if existing is not None and existing is not msg_type:
            raise TypeError(f"message type {key} already registered by {existing.__name__}")
        if existing is None:
            self._types[key] = msg_type
            self._names.add(key[0])
            self._decoders[msg_type] = msgspec.msgpack.Decoder(msg_type)
            self._may_hold_floats[msg_type] = _may_hold_floats(mi.type_info(msg_type), set())

    def lookup(self, name: str, version: int) -> type[Message]:
        try:
            return self._types[(name, version)]
        except KeyError:
            raise UnknownMessageType(f"{name} v{version}") from None

    def __contains__(self, key: tuple[str, int]) -> bool:
        return key in self._types

    def knows_name(self, name: str) -> bool:
        """True when some version of `name` is registered (an unknown version, not type)."""
        return name in self._names

    def encode(self, msg: Message) -> bytes:
        return self._encoder.encode(msg)

    def validate(self, msg: Message) -> None:
        """Raise ValueError when `msg` holds a non-finite float or fails its own `check()`."""
        if self._may_hold_floats.get(type(msg), True):
            _reject_non_finite(msg, type(msg).__name__)
        msg.check()

    def decode(self, name: str, version: int, payload: bytes) -> Message:
        """Decode and validate a payload; raises UnknownMessageType, msgspec or ValueError."""
        msg_type = self.lookup(name, version)
        msg: Message = self._decoders[msg_type].decode(payload)
        self.validate(msg)
        return msg


def type_key(msg_type: type[Message]) -> tuple[str, int]:
    """The (TYPE, VERSION) a message class is known by on the wire."""
    if not (isinstance(msg_type, type) and issubclass(msg_type, Message)):
        raise TypeError(f"{msg_type!r} is not a swarmlink Message subclass")
    name = getattr(msg_type, "TYPE", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"{msg_type.__name__} has no TYPE name")
    version = msg_type.VERSION
    if not isinstance(version, int) or isinstance(version, bool) or version < 0:
        raise TypeError(f"{msg_type.__name__}.VERSION must be a non-negative int")
    return name, version


def _may_hold_floats(info: mi.Type, seen: set[int]) -> bool:
    """Whether a value of this (msgspec-inspected) type can contain a float anywhere."""
    if id(info) in seen:
        return False
    seen.add(id(info))
    if isinstance(info, mi.FloatType | mi.AnyType | mi.CustomType | mi.DecimalType):
        return True
    if isinstance(info, mi.StructType | mi.DataclassType | mi.TypedDictType | mi.NamedTupleType):
        return any(_may_hold_floats(f.type, seen) for f in info.fields)
    if isinstance(info, mi.UnionType):
        return any(_may_hold_floats(t, seen) for t in info.types)
    if isinstance(info, mi.TupleType):
        return any(_may_hold_floats(t, seen) for t in info.item_types)
    if isinstance(info, mi.DictType):
        return _may_hold_floats(info.key_type, seen) or _may_hold_floats(info.value_type, seen)
    if isinstance(info, mi.CollectionType):
        return _may_hold_floats(info.item_type, seen)
    return False


def _reject_non_finite(value: object, where: str) -> None:
    """Raise ValueError naming the first NaN or infinity found inside `value`."""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where} is {value!r}: only finite floats are allowed")
    elif isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            _reject_non_finite(getattr(value, name), f"{where}.{name}")
    elif isinstance(value, str | bytes | int | bool) or value is None:
        return
    elif isinstance(value, dict):
        for key, item in value.items():
            _reject_non_finite(key, f"{where} key")
            _reject_non_finite(item, f"{where}[{key!r}]")
    elif isinstance(value, list | tuple | set | frozenset):
        for index, item in enumerate(value):
            _reject_non_finite(item, f"{where}[{index}]")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for field in dataclasses.fields(value):
            _reject_non_finite(getattr(value, field.name), f"{where}.{field.name}")
