"""The live stream behind the page: a snapshot when a page connects, then one update per tick
with what changed, encoded once however many pages listen (server-sent events).

A page that cannot keep up (its queue full) is dropped; its browser reconnects and starts
again from a snapshot. A new mission sends everyone a snapshot instead of an update.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import msgspec
import structlog

from ground.web.model import FleetPicture, Heard, MissionPart, coverage_of
from ground.web.schema import Doc, StateDoc, TrackDoc, UpdateDoc

log = structlog.get_logger(__name__)

UPDATE_HZ = 4.0
QUEUE_LIMIT = 32
RETRY_MS = 1000
"""How soon a browser reconnects after the stream broke (the SSE `retry` field)."""

D = TypeVar("D", bound=Doc)
_encoder = msgspec.json.Encoder()


def sse(event: str, data: bytes) -> bytes:
    """One server-sent event (msgspec's JSON never holds a newline)."""
    return b"event: " + event.encode() + b"\ndata: " + data + b"\n\n"


@dataclass
class _Sent:
    """What the stream has sent so far, to diff the next tick against."""

    mission_id: str = ""
    part: MissionPart | None = None
    routes: dict[str, tuple[str, ...]] = field(default_factory=dict)
    keyed: dict[str, dict[Hashable, Doc]] = field(default_factory=dict)
    gaps: tuple[Doc, ...] = ()
    event_seq: int = 0
    tracks: dict[str, tuple[int, int]] = field(default_factory=dict)  # id -> (epoch, length)


class Feed:
    """Ticks the picture at UPDATE_HZ and fans the encoded events out to subscribers."""

    def __init__(self, picture: FleetPicture, heard: Callable[[], Heard],
                 clock: Callable[[], float] = time.time) -> None:
        self.picture = picture
        self.heard = heard
        self.clock = clock
        self.ended = False
        self.ticks = 0
        self._queues: set[asyncio.Queue[bytes | None]] = set()
        self._sent = _Sent()
        self._final: StateDoc | None = None

    # -- subscribers ------------------------------------------------------------------------

    def subscribe(self) -> asyncio.Queue[bytes | None]:
        """A queue that starts with a snapshot and then gets every update; None ends it."""
        queue: asyncio.Queue[bytes | None] = asyncio.Queue(QUEUE_LIMIT)
        if not self.ended:
            self._catch_up(self.heard())
        queue.put_nowait(b"retry: " + str(RETRY_MS).encode() + b"\n\n"
                         + sse("snapshot", _encoder.encode(self.document())))
        if self.ended:
            queue.put_nowait(None)
        else:
            self._queues.add(queue)
        return queue

    def unsubscribe(self, queue: asyncio.Queue[bytes | None]) -> None:
        self._queues.discard(queue)

    @property
    def listeners(self) -> int:
        return len(self._queues)

    def _publish(self, chunk: bytes) -> None:
        for queue in list(self._queues):
            try:
                queue.put_nowait(chunk)
            except asyncio.QueueFull:
                self._queues.discard(queue)
                _end(queue)
                log.warning("web_page_too_slow", dropped="its stream; it reconnects")

    # -- the picture ------------------------------------------------------------------------

    def document(self) -> StateDoc:
        """The whole state now (or the last one, once the feed has ended)."""
        if self._final is not None:
            return self._final
        return self.picture.document(self.heard(), self.clock(), ended=False)

    def tick(self) -> None:
        """Publish what changed since the previous tick (everything, for a new mission)."""
        if self.ended:
            return
        self.ticks += 1
        heard, now = self.heard(), self.clock()
        self.picture.tick(heard, now)
        if not self._catch_up(heard):
            self._publish(sse("update", _encoder.encode(self._update(heard, now))))

    def _catch_up(self, heard: Heard) -> bool:
        """On a new mission every page gets a snapshot and the diffs start afresh; True then."""
        if heard.state.mission_id == self._sent.mission_id:
            return False
        doc = self.picture.document(heard, self.clock())
        self._publish(sse("snapshot", _encoder.encode(doc)))
        self._sent = self._baseline(heard, doc)
        return True

    def end(self) -> None:
        """Send a last update marked ended, then close every stream; the final document
        stays what `document()` returns."""
        if self.ended:
            return
        self.tick()
        heard, now = self.heard(), self.clock()
        self._final = self.picture.document(heard, now, ended=True)
        self.ended = True
        self._publish(sse("end", _encoder.encode(self._final)))
        for queue in list(self._queues):
            _end(queue)
        self._queues.clear()

    async def run(self) -> None:
        """Tick until cancelled; a tick that fails is logged and the next one tried."""
        interval = 1.0 / UPDATE_HZ
        while not self.ended:
            await asyncio.sleep(interval)
            try:
                self.tick()
            except Exception as exc:  # a bug here must cost one update, never the view
                log.error("live_view_tick_failed", error=repr(exc), exc_info=exc)

    # -- diffs ------------------------------------------------------------------------------

    def _baseline(self, heard: Heard, doc: StateDoc) -> _Sent:
        sent = _Sent(mission_id=heard.state.mission_id, routes=doc.routes,
                     event_seq=self.picture.timeline.seq, gaps=doc.gaps)
        sent.keyed = {
            "drones": {d.id: d for d in doc.drones},
            "waypoints": {w.id: w for w in doc.plant.waypoints},
            "passes": {p.id: p for p in doc.plant.passes},
            "rejections": {r.capture_id: r for r in doc.rejections},
            "footprints": {f.capture_id: f for f in doc.footprints},
        }
        sent.tracks = {d: (t.epoch, len(t.points)) for d, t in self.picture.tracks.items()}
        sent.part = self.picture.mission_part(heard.state)
        return sent

    def _changed(self, name: str, docs: Sequence[D], key: Callable[[D], Hashable]) -> tuple[D, ...]:
        known = self._sent.keyed.setdefault(name, {})
        changed = []
        for doc in docs:
            k = key(doc)
            if known.get(k) != doc:
                known[k] = doc
                changed.append(doc)
        return tuple(changed)

    def _tracks(self) -> dict[str, TrackDoc]:
        pieces = {}
        for drone_id, track in self.picture.tracks.items():
            epoch, length = self._sent.tracks.get(drone_id, (track.epoch, 0))
            start = length if epoch == track.epoch else 0
            if start < len(track.points) or epoch != track.epoch:
                pieces[drone_id] = TrackDoc(start=start, points=tuple(track.points[start:]))
            self._sent.tracks[drone_id] = (track.epoch, len(track.points))
        return pieces

    def _update(self, heard: Heard, now: float) -> UpdateDoc:
        picture = self.picture
        part = picture.mission_part(heard.state)
        layers = part.layers
        events = picture.timeline.since(self._sent.event_seq)
        self._sent.event_seq = picture.timeline.seq
        gaps = None if layers.gaps == self._sent.gaps else layers.gaps
        self._sent.gaps = layers.gaps
        fresh = part is not self._sent.part  # the mission state changed since the last tick
        self._sent.part = part
        routes: dict[str, tuple[str, ...]] = {}
        if fresh:
            before = self._sent.routes
            routes = {d: r for d, r in part.routes.items() if before.get(d) != r}
            routes |= {d: () for d in before if d not in part.routes}  # nothing left to do
            self._sent.routes = part.routes
        return UpdateDoc(
            generated_at=now, mission_id=heard.state.mission_id, ended=False,
            progress=part.progress, coverage=coverage_of(part),
            drones=self._changed("drones", picture.drones(heard, now), lambda d: d.id),
            routes=routes,
            waypoints=self._changed("waypoints", part.waypoints, lambda w: w.id) if fresh else (),
            passes=self._changed("passes", layers.passes, lambda p: p.id) if fresh else (),
            rejections=self._changed("rejections", picture.rejection_docs(heard),
                                     lambda r: r.capture_id),
            footprints=(self._changed("footprints", layers.footprints, lambda f: f.capture_id)
                        if fresh else ()),
            gaps=gaps, events=events, tracks=self._tracks(),
        )


def _end(queue: asyncio.Queue[bytes | None]) -> None:
    """Make the queue's reader stop, even when the queue is full."""
    while True:
        try:
            queue.put_nowait(None)
            return
        except asyncio.QueueFull:
            queue.get_nowait()
