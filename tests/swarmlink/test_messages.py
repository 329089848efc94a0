"""Message registry: type keys, decoding, validation, and rejection of non-finite floats."""

from __future__ import annotations

import math

import msgspec
import pytest

from swarmlink import Message, MessageRegistry, UnknownMessageType


class Point(msgspec.Struct, frozen=True):
    x: float
    y: float


class Track(Message, frozen=True):
    TYPE = "test.track"
    points: list[Point]
    weights: dict[str, float] = msgspec.field(default_factory=dict)
    best: float | None = None


class Count(Message, frozen=True):
    TYPE = "test.count"
    VERSION = 2
    n: int

    def check(self) -> None:
        if self.n > 10:
            raise ValueError("n too large")


def registry() -> MessageRegistry:
    reg = MessageRegistry()
    reg.add(Track)
    reg.add(Count)
    return reg


def test_round_trip_of_a_nested_message() -> None:
    reg = registry()
    msg = Track(points=[Point(1.0, 2.0)], weights={"a": 0.5}, best=3.0)
    assert reg.decode("test.track", 1, reg.encode(msg)) == msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["nested", "dict value", "optional"])
def test_non_finite_floats_are_rejected_anywhere_at_decode(bad: float, where: str) -> None:
    reg = registry()
    fields: dict[str, object] = {"points": [{"x": 0.0, "y": 0.0}]}
    if where == "nested":
        fields["points"] = [{"x": 0.0, "y": 0.0}, {"x": bad, "y": 1.0}]
    elif where == "dict value":
        fields["weights"] = {"w": bad}
    else:
        fields["best"] = bad
    payload = msgspec.msgpack.encode(fields)  # what a peer could send: msgspec accepts NaN
    with pytest.raises(ValueError, match="finite"):
        reg.decode("test.track", 1, payload)


def test_validate_rejects_non_finite_before_sending() -> None:
    with pytest.raises(ValueError, match=r"points\[0\]\.x"):
        registry().validate(Track(points=[Point(math.nan, 0.0)]))


def test_semantic_check_runs_on_decode() -> None:
    reg = registry()
    with pytest.raises(ValueError, match="too large"):
        reg.decode("test.count", 2, msgspec.msgpack.encode({"n": 11}))


def test_unknown_name_and_version_are_distinguished() -> None:
    reg = registry()
    with pytest.raises(UnknownMessageType):
        reg.decode("test.count", 1, b"\x80")
    assert reg.knows_name("test.count") and not reg.knows_name("test.other")


def test_two_classes_cannot_share_a_type_key() -> None:
    class Impostor(Message, frozen=True):
        TYPE = "test.count"
        VERSION = 2

    reg = registry()
    reg.add(Count)  # same class again is fine
    with pytest.raises(TypeError, match="already registered"):
        reg.add(Impostor)


def test_a_message_class_needs_a_type_name() -> None:
    class Nameless(Message, frozen=True):
        pass

    with pytest.raises(TypeError, match="no TYPE"):
        MessageRegistry().add(Nameless)
