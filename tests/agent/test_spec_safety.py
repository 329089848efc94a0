"""The mission spec's later fields (a target's speed, the safety volumes, the site conditions):
a mission without them is the same bytes and id as before they existed, one with them names
them in its id, and volumes a PX4 would refuse are refused by every drone's check."""

from __future__ import annotations

import hashlib
import math

import msgspec
import pytest

from agent.kb.conditions import SiteConditions
from agent.kb.facts import MissionSpec, Target
from agent.kb.safety import (
    MAX_FENCE_ITEMS,
    MAX_RALLY_POINTS,
    FenceCircle,
    FencePolygon,
    RallyPoint,
    SafetyVolumes,
)
from agent.messages import MissionStart

TARGETS = (Target("w1", 47.0, 8.0), Target("w2", 47.001, 8.0, 30.0, "r1"))
SQUARE = FencePolygon(True, ((46.99, 7.99), (46.99, 8.01), (47.01, 8.01), (47.01, 7.99)))
VOLUMES = SafetyVolumes(polygons=(SQUARE,), circles=(FenceCircle(False, 47.0, 8.005, 20.0),),
                        rally=(RallyPoint(47.0, 7.995, 15.0),))


class FirstReleaseSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The spec as the first release decodes it."""

    mission_id: str
    fleet_id: str
    name: str
    issued_at: float
    altitude_m: float
    waypoints: tuple[dict[str, object], ...]


def test_a_mission_without_the_later_fields_is_the_first_releases_bytes_and_id() -> None:
    spec = MissionSpec.create("fleet", "plain", 5.0, 20.0, TARGETS)
    body = msgspec.msgpack.encode(("fleet", "plain", 5.0, 20.0, TARGETS))
    assert spec.mission_id == hashlib.sha256(body).hexdigest()[:16]
    old = msgspec.msgpack.decode(msgspec.msgpack.encode(spec), type=FirstReleaseSpec)
    assert old.mission_id == spec.mission_id and "speed_m_s" not in old.waypoints[0]
    assert MissionSpec.create("fleet", "plain", 5.0, 20.0, TARGETS,
                              conditions=SiteConditions()).mission_id == spec.mission_id


def test_volumes_conditions_and_speeds_travel_and_are_part_of_the_id() -> None:
    fast = (Target("w1", 47.0, 8.0, speed_m_s=3.0), TARGETS[1])
    spec = MissionSpec.create("fleet", "full", 5.0, 20.0, fast, safety=VOLUMES,
                              conditions=SiteConditions(780.0, 24.0, 3.5))
    sent = msgspec.msgpack.decode(msgspec.msgpack.encode(MissionStart(spec=spec)),
                                  type=MissionStart)
    sent.check()
    assert sent.spec == spec and sent.spec.volumes == VOLUMES
    assert sent.spec.site_conditions == SiteConditions(780.0, 24.0, 3.5)
    plain = MissionSpec.create("fleet", "full", 5.0, 20.0, fast)
    assert len({spec.mission_id, plain.mission_id,
                MissionSpec.create("fleet", "full", 5.0, 20.0, TARGETS, safety=VOLUMES,
                                   conditions=spec.site_conditions).mission_id}) == 3
    forged = msgspec.structs.replace(spec, safety=SafetyVolumes())
    with pytest.raises(ValueError, match="mission_id does not match"):
        forged.check()


def _ring(n: int) -> FencePolygon:
    return FencePolygon(True, tuple((47.0 + 0.01 * math.sin(2 * math.pi * k / n),
                                     8.0 + 0.01 * math.cos(2 * math.pi * k / n))
                                    for k in range(n)))


@pytest.mark.parametrize(("volumes", "message"), [
    (SafetyVolumes(polygons=(_ring(MAX_FENCE_ITEMS),), circles=(VOLUMES.circles[0],)),
     "takes 64 items"),
    (SafetyVolumes(rally=(RallyPoint(47.0, 8.0, 10.0),) * (MAX_RALLY_POINTS + 1)),
     "8 rally points"),
    (SafetyVolumes(polygons=(FencePolygon(True, ((47.0, 8.0), (47.01, 8.01), (47.0, 8.01),
                                                 (47.01, 8.0))),)), "edges cross"),
])
def test_volumes_a_px4_would_refuse_are_refused(volumes: SafetyVolumes, message: str) -> None:
    spec = MissionSpec.create("fleet", "x", 5.0, 20.0, TARGETS, safety=volumes)
    with pytest.raises(ValueError, match=message):
        spec.check()


def test_a_speed_outside_what_a_drone_flies_is_refused() -> None:
    spec = MissionSpec.create("fleet", "x", 5.0, 20.0, (Target("w1", 47.0, 8.0, speed_m_s=40.0),))
    with pytest.raises(ValueError, match=r"speed_m_s 40\.0 outside"):
        spec.check()


def test_inside_and_outside_the_fence() -> None:
    assert VOLUMES.outside(47.0, 8.0) == ""
    assert VOLUMES.outside(47.0, 8.005) == "inside a geofence exclusion area"
    assert VOLUMES.outside(47.05, 8.0) == "outside the geofence's inclusion area"
    assert SafetyVolumes().outside(0.0, 0.0) == ""
