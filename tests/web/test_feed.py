"""The live stream: a snapshot first, then updates that carry only what changed, encoded once
for every page; a page that falls behind is dropped, the end is told to everyone."""

from __future__ import annotations

import asyncio
from typing import Any

import msgspec

from agent.kb.facts import Facts
from agent.kb.state import MissionState
from ground.web.feed import QUEUE_LIMIT, Feed
from ground.web.model import FleetPicture, Heard
from ground.web.schema import StateDoc, UpdateDoc
from tests.web.support import assignments, inspected, merged, spec, status


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def events(queue: asyncio.Queue[bytes | None]) -> list[tuple[str, Any]]:
    """Drain the queue into (event name, decoded data); None (the end) as ("closed", None)."""
    out: list[tuple[str, Any]] = []
    while not queue.empty():
        chunk = queue.get_nowait()
        if chunk is None:
            out.append(("closed", None))
            continue
        for block in chunk.decode().split("\n\n"):
            lines = dict(line.split(": ", 1) for line in block.splitlines() if ": " in line)
            if "event" in lines:
                kind = StateDoc if lines["event"] in ("snapshot", "end") else UpdateDoc
                out.append((lines["event"], msgspec.json.decode(lines["data"], type=kind)))
    return out


def fleet() -> tuple[Feed, FleetPicture, MissionState, Clock]:
    state, picture, clock = MissionState(), FleetPicture("fleet", 3), Clock()
    mission = spec()
    picture.facts(merged(state, Facts(mission.mission_id, spec=mission)), state, 1000.0)
    picture.facts(merged(state, assignments(mission, {"1": ["w0", "w1"], "2": ["w2"]})),
                  state, 1000.0)
    feed = Feed(picture, lambda: Heard(state, frozenset({"1", "2"}), {}), clock)
    return feed, picture, state, clock


def test_a_page_gets_a_snapshot_then_only_what_changed() -> None:
    feed, picture, state, clock = fleet()
    mission = state.spec
    assert mission is not None
    feed.tick()  # the stream's baseline for this mission
    queue = feed.subscribe()
    [(name, snapshot)] = events(queue)
    assert name == "snapshot" and len(snapshot.plant.waypoints) == 6

    feed.tick()
    [(_, quiet)] = events(queue)
    assert quiet.waypoints == () and quiet.events == () and quiet.tracks == {}
    assert quiet.drones == () and quiet.routes == {} and quiet.gaps is None

    picture.status(status("1", mission.mission_id, lat=37.4420), "1", clock.now)
    picture.facts(merged(state, inspected(mission, "w0", "1")), state, clock.now)
    feed.tick()
    [(_, update)] = events(queue)
    assert [(w.id, w.state) for w in update.waypoints] == [("w0", "inspected")]
    assert update.progress.inspected == 1
    assert [d.id for d in update.drones] == ["1"]  # drone 2 said nothing new
    assert update.routes == {"1": ("w1",)}  # drone 2's is as it was
    assert update.tracks["1"].start == 0 and len(update.tracks["1"].points) == 1

    picture.status(status("1", mission.mission_id, lat=37.4430), "1", clock.now)
    feed.tick()
    [(_, moved)] = events(queue)
    assert moved.tracks["1"].start == 1 and moved.tracks["1"].points == ((-5.9876, 37.443),)
    assert moved.waypoints == () and moved.routes == {}

    picture.facts(merged(state, inspected(mission, "w2", "2")), state, clock.now)
    feed.tick()
    [(_, emptied)] = events(queue)
    assert emptied.routes == {"2": ()}  # nothing left for drone 2


def test_a_new_mission_sends_everyone_a_snapshot() -> None:
    feed, picture, state, _ = fleet()
    feed.tick()
    queue = feed.subscribe()
    events(queue)
    newer = spec(issued_at=5000.0, name="re-issued")
    picture.facts(merged(state, Facts(newer.mission_id, spec=newer)), state, 5000.0)
    feed.tick()
    [(name, doc)] = events(queue)
    assert name == "snapshot" and doc.mission.name == "re-issued"


def test_a_page_that_falls_behind_is_dropped_and_the_others_keep_going() -> None:
    feed, _, _, _ = fleet()
    slow, fast = feed.subscribe(), feed.subscribe()
    for _ in range(QUEUE_LIMIT + 5):
        feed.tick()
        events(fast)
    assert feed.listeners == 1
    assert events(slow)[-1] == ("closed", None)


def test_the_end_reaches_every_page_and_stays_the_state() -> None:
    feed, picture, state, clock = fleet()
    queue = feed.subscribe()
    feed.end()
    names = [name for name, _ in events(queue)]
    assert names[0] == "snapshot" and names[-2:] == ["end", "closed"]
    clock.now += 60
    picture.status(status("1", state.mission_id, state="later"), "1", clock.now)
    assert feed.document().ended and feed.document().generated_at == 1000.0
    late = feed.subscribe()
    assert [name for name, _ in events(late)] == ["snapshot", "closed"]
