"""What the drones add for the live view: DroneStatus's heading and work item (old senders and
old receivers still understand each other) and the thumbnail of a rejected capture, sent once
from the capture path, bounded in size and rate."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import msgspec
import numpy as np
import pytest

import quality
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import SIM_FAULT_FILE, Shot, SimCamera, schedule_sim_camera_fault
from agent.capture.store import CaptureStore
from agent.capture.thumbnail import THUMBNAIL_LONG_SIDE_PX, RejectThumbnails, encode_thumbnail
from agent.messages import THUMBNAIL_MAX_BYTES, DroneStatus, RejectThumbnail
from swarmlink import InProcNetwork, MessageRegistry
from tests.web.support import status


class StatusBefore(msgspec.Struct, frozen=True, kw_only=True):
    """DroneStatus as drones sent it before heading and work existed."""

    drone_id: str
    incarnation: int
    mission_id: str
    state: str
    battery_pct: float
    lat: float
    lon: float
    rel_alt_m: float
    in_air: bool
    assigned: int
    inspected: int
    rejected: int
    distance_m: float
    digest: str
    sent_at: float


def decode_status(payload: bytes) -> DroneStatus:
    registry = MessageRegistry()
    registry.add(DroneStatus)
    message = registry.decode(DroneStatus.TYPE, DroneStatus.VERSION, payload)
    assert isinstance(message, DroneStatus)
    return message


def test_a_status_from_an_older_drone_still_decodes() -> None:
    fields = {f: getattr(status("1", "m"), f) for f in StatusBefore.__struct_fields__}
    old = msgspec.msgpack.encode(StatusBefore(**fields))
    decoded = decode_status(old)
    assert (decoded.heading_deg, decoded.work, decoded.lat) == (None, "", fields["lat"])


def test_an_older_receiver_reads_a_new_status() -> None:
    new = msgspec.msgpack.encode(status("1", "m", heading_deg=10.0, work="w3"))
    assert msgspec.msgpack.decode(new, type=StatusBefore).drone_id == "1"


@pytest.mark.parametrize("heading", [-1.0, 360.5])
def test_a_heading_off_the_compass_is_refused(heading: float) -> None:
    payload = msgspec.msgpack.encode(status("1", "m", heading_deg=heading))
    with pytest.raises(msgspec.ValidationError, match="heading_deg"):
        decode_status(payload)


def thumbnail(**fields: Any) -> RejectThumbnail:
    values: dict[str, Any] = {"mission_id": "m", "capture_id": "1-w0-aa", "waypoint_id": "w0",
                              "lat": 37.0, "lon": -5.0, "reasons": ("blur",),
                              "jpeg": b"\xff\xd8\xff" + bytes(100)}
    values.update(fields)
    return RejectThumbnail(**values)


@pytest.mark.parametrize(("fields", "why"), [
    ({"jpeg": b"\xff\xd8\xff" + bytes(THUMBNAIL_MAX_BYTES)}, "length"),
    ({"jpeg": b"GIF89a" + bytes(10)}, "not a JPEG"),
    ({"reasons": tuple(f"r{i}" for i in range(9))}, "length"),
])
def test_a_thumbnail_out_of_bounds_is_refused(fields: dict[str, Any], why: str) -> None:
    registry = MessageRegistry()
    registry.add(RejectThumbnail)
    payload = msgspec.msgpack.encode(thumbnail(**fields))
    with pytest.raises((msgspec.ValidationError, ValueError), match=why):
        registry.decode(RejectThumbnail.TYPE, RejectThumbnail.VERSION, payload)


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_a_frame_becomes_a_small_jpeg(kind: quality.synth.Kind) -> None:
    frame = quality.synth.render(kind, 640, 512, seed=3)
    jpeg = encode_thumbnail(frame)
    assert jpeg is not None and jpeg.startswith(b"\xff\xd8\xff")
    assert len(jpeg) <= THUMBNAIL_MAX_BYTES
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image.shape[:2] == (154, THUMBNAIL_LONG_SIDE_PX)
    assert image.std() > 5  # a picture, not a flat grey (thermal is stretched)


async def test_a_rejected_capture_sends_one_thumbnail_and_peers_ignore_it(
        tmp_path: Path) -> None:
    network = InProcNetwork(fleet_id="fleet")
    drone, peer, operator = network.node("1"), network.node("2"), network.node(
        "op", role="operator")
    heard: list[RejectThumbnail] = []
    operator.client().register(RejectThumbnail, lambda msg, _sender: heard.append(msg))
    clock = [100.0]
    pool = ThreadPoolExecutor(max_workers=1)
    thumbnails = RejectThumbnails(drone.client(), pool, clock=lambda: clock[0])
    RejectThumbnails(peer.client(), pool)
    schedule_sim_camera_fault(tmp_path, "blur", 0)
    camera = SimCamera("rgb", 640, 512, pool, fault_file=tmp_path / SIM_FAULT_FILE)
    pipeline = CapturePipeline("1", camera, CaptureStore(tmp_path / "captures"),
                               quality.defaults("rgb"), pool, thumbnails=thumbnails)
    for node in (drone, peer, operator):
        await node.start()
    try:
        outcomes = []
        for t in (100.0, 101.0, 103.0):  # the second within the rate limit
            clock[0] = t
            outcomes.append(await pipeline.capture("m1", Shot("w0", 37.1, -5.1, 20.0, t)))
        await network.settle()
    finally:
        for node in (drone, peer, operator):
            await node.stop()
        pool.shutdown()
    assert [o.ok for o in outcomes] == [False, False, False]
    assert (thumbnails.sent, thumbnails.skipped) == (2, 1)
    assert [m.capture_id for m in heard] == [outcomes[0].fact.capture_id,
                                             outcomes[2].fact.capture_id]
    first = heard[0]
    assert (first.mission_id, first.waypoint_id, first.lat) == ("m1", "w0", 37.1)
    assert first.reasons == tuple(outcomes[0].report.reasons)  # type: ignore[union-attr]
    assert peer.metrics.of(RejectThumbnail.TYPE).delivered == 2  # handled, not dropped
    await asyncio.sleep(0)
