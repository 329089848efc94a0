"""The live view's HTTP side (aiohttp's test client) over a real operator link on the in-process
SwarmLink transport: the page, the state, the stream, thumbnails, and who may see them."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

import msgspec
import pytest
from aiohttp.test_utils import TestClient, TestServer

from agent.kb.facts import Facts
from agent.messages import DroneStatus, FactsUpdate, RejectThumbnail
from ground.operator_link import OperatorLink
from ground.web import Bind, LiveView, parse_bind
from ground.web.access import TOKEN_COOKIE, AccessGuard
from ground.web.schema import StateDoc
from swarmlink import InProcNetwork, InProcNode
from tests.support import eventually
from tests.web.support import assignments, rejected, spec, status

JPEG = b"\xff\xd8\xff\xe0" + bytes(200)
LOOPBACK = Bind("127.0.0.1", 8470)


@dataclass
class Fleet:
    network: InProcNetwork
    link: OperatorLink
    drone: InProcNode
    view: LiveView
    client: TestClient


@pytest.fixture
async def fleet(tmp_path: Path) -> AsyncIterator[Fleet]:
    network = InProcNetwork(fleet_id="fleet")
    op_node = network.node("operator", role="operator")
    link = OperatorLink(op_node.config, tmp_path, serve=False, node=op_node)
    drone = network.node("1")
    view = LiveView(LOOPBACK, max_attempts=3)
    async with link:
        await drone.start()
        await network.settle()  # the drone and the operator have verified each other
        view.attach(link)
        client = TestClient(TestServer(view.app, host="127.0.0.1"))
        await client.start_server()
        try:
            yield Fleet(network, link, drone, view, client)
        finally:
            await client.close()
            view.feed.end()
            await drone.stop()


def send_mission(fleet: Fleet) -> str:
    mission = spec()
    facts = assignments(mission, {"1": ["w0", "w1", "w2"]})
    send = fleet.drone.client().forward
    send(FactsUpdate, FactsUpdate(facts=Facts(mission.mission_id, spec=mission)))
    send(FactsUpdate, FactsUpdate(facts=facts))
    send(DroneStatus, status("1", mission.mission_id, heading_deg=45.0, work="w0"))
    return mission.mission_id


async def state_of(client: TestClient) -> StateDoc:
    response = await client.get("/api/state")
    assert response.status == 200
    return msgspec.json.decode(await response.read(), type=StateDoc)


async def test_the_page_and_its_assets_come_from_the_package(fleet: Fleet) -> None:
    page = await fleet.client.get("/")
    assert page.status == 200 and page.content_type == "text/html"
    html = await page.text()
    assert 'src="/static/app.js"' in html and 'id="map"' in html
    assert "default-src 'self'" in page.headers["Content-Security-Policy"]
    for name, kind in (("app.js", "text/javascript"), ("style.css", "text/css")):
        asset = await fleet.client.get(f"/static/{name}")
        assert asset.status == 200 and asset.content_type == kind
        assert len(await asset.read()) > 1000
    assert (await fleet.client.get("/static/../server.py")).status == 404
    assert (await fleet.client.get("/static/index.htm")).status == 404


async def test_the_state_follows_what_the_operator_hears(fleet: Fleet) -> None:
    mission_id = send_mission(fleet)
    await fleet.network.settle()
    doc = await state_of(fleet.client)
    assert doc.mission is not None and doc.mission.id == mission_id
    assert len(doc.plant.waypoints) == 6 and doc.progress.assigned == 3
    [drone] = doc.drones
    assert (drone.id, drone.state, drone.heading, drone.work, drone.link) == (
        "1", "inspecting 1/3", 45.0, "w0", "ok")
    assert doc.routes == {"1": ("w0", "w1", "w2")}
    assert [e.kind for e in doc.events] == ["joined", "mission", "auction"]

    fleet.network.kill("1")
    assert await eventually(lambda: "1" not in fleet.link.drones, 5.0)
    lost = await state_of(fleet.client)
    assert (lost.drones[0].state, lost.drones[0].link) == ("lost", "lost")
    assert lost.events[-1].kind == "lost" and lost.events[-1].drone_id == "1"


async def test_the_stream_starts_with_a_snapshot_and_goes_on_with_updates(fleet: Fleet) -> None:
    send_mission(fleet)
    await fleet.network.settle()
    response = await fleet.client.get("/api/stream")
    assert response.status == 200 and response.content_type == "text/event-stream"
    ticker = asyncio.create_task(fleet.view.feed.run())
    try:
        seen: list[str] = []
        while len(seen) < 3:
            line = (await asyncio.wait_for(response.content.readline(), 5.0)).decode()
            if line.startswith("event: "):
                seen.append(line.removeprefix("event: ").strip())
            elif line.startswith("data: ") and seen[-1] == "snapshot":
                snapshot = json.loads(line.removeprefix("data: "))
                assert snapshot["drones"][0]["id"] == "1"
    finally:
        ticker.cancel()
        response.close()
    assert seen[0] == "snapshot" and set(seen[1:]) == {"update"}


async def test_a_rejected_captures_thumbnail_is_served(fleet: Fleet) -> None:
    mission_id = send_mission(fleet)
    mission = spec()
    send = fleet.drone.client().forward
    send(FactsUpdate, FactsUpdate(facts=rejected(mission, "w0", "1", "1-w0-c0ffee")))
    for capture in ("1-w0-c0ffee", "2-w1-beef"):  # the second names another drone's capture
        send(RejectThumbnail, RejectThumbnail(
            mission_id=mission_id, capture_id=capture, waypoint_id="w0", lat=37.4419,
            lon=-5.9876, reasons=("blur",), jpeg=JPEG))
    await fleet.network.settle()
    [rejection] = (await state_of(fleet.client)).rejections
    assert rejection.thumbnail == "/api/thumbnails/1-w0-c0ffee.jpg"
    image = await fleet.client.get(rejection.thumbnail)
    assert image.status == 200 and image.content_type == "image/jpeg"
    assert await image.read() == JPEG
    assert (await fleet.client.get("/api/thumbnails/2-w1-beef.jpg")).status == 404


async def test_the_schema_documents_the_state(fleet: Fleet) -> None:
    schema = await (await fleet.client.get("/api/schema")).json()
    drone = schema["$defs"]["DroneDoc"]
    assert {"id", "lat", "lon", "alt", "heading", "state", "battery"} <= set(drone["required"])
    assert {"drones", "progress", "coverage", "events"} <= set(
        schema["$defs"]["StateDoc"]["required"])
    config = await (await fleet.client.get("/api/config")).json()
    assert config == {"tiles": None}


async def test_with_a_token_nothing_is_served_without_it() -> None:
    view = LiveView(LOOPBACK, require_token=True)  # the mode a non-loopback bind is in
    token = view.guard.token
    assert token is not None and len(token) >= 32
    async with TestClient(TestServer(view.app, host="127.0.0.1")) as client:
        for path in ("/", "/api/state", "/api/stream", "/static/app.js"):
            missing = await client.get(path)
            assert missing.status == 401, path
            assert missing.headers["WWW-Authenticate"] == "Bearer"
        assert (await client.get("/api/state", params={"token": "guess"})).status == 403
        bearer = await client.get("/api/state", headers={"Authorization": f"Bearer {token}"})
        assert bearer.status == 200
        client.session.cookie_jar.clear()
        page = await client.get("/", params={"token": token})
        assert page.status == 200
        assert page.cookies[TOKEN_COOKIE]["httponly"]
        assert (await client.get("/api/state")).status == 200  # the cookie carries it now
    view.feed.end()


async def test_on_loopback_only_a_loopback_host_name_is_answered() -> None:
    view = LiveView(LOOPBACK)
    assert view.guard.token is None
    async with TestClient(TestServer(view.app, host="127.0.0.1")) as client:
        assert (await client.get("/api/state")).status == 200
        rebound = await client.get("/api/state", headers={"Host": "evil.example:8470"})
        assert rebound.status == 403
        for name in ("localhost:8470", "[::1]:8470", "127.0.0.2"):
            assert (await client.get("/", headers={"Host": name})).status == 200, name
    view.feed.end()


@pytest.mark.parametrize(("text", "bind", "token"), [
    ("127.0.0.1:8080", Bind("127.0.0.1", 8080), False),
    ("8080", Bind("127.0.0.1", 8080), False),
    (":9000", Bind("127.0.0.1", 9000), False),
    ("localhost:80", Bind("localhost", 80), False),
    ("[::1]:8470", Bind("::1", 8470), False),
    ("0.0.0.0:8470", Bind("0.0.0.0", 8470), True),
    ("192.168.4.2:8470", Bind("192.168.4.2", 8470), True),
    ("laptop.local:8470", Bind("laptop.local", 8470), True),
])
def test_any_address_but_loopback_needs_a_token(text: str, bind: Bind, token: bool) -> None:
    assert parse_bind(text) == bind
    assert (AccessGuard.for_bind(bind).token is not None) is token


@pytest.mark.parametrize("text", ["", "host:", "host:0", "host:70000", "::1:80", "a:b"])
def test_a_malformed_address_is_refused(text: str) -> None:
    with pytest.raises(ValueError, match=r"port|brackets"):
        parse_bind(text)


def test_the_url_carries_the_token_only_when_one_is_needed() -> None:
    assert Bind("::1", 8470).url() == "http://[::1]:8470/"
    assert Bind("0.0.0.0", 1).url("abc") == "http://0.0.0.0:1/?token=abc"


async def test_a_tile_server_is_the_only_other_origin_the_page_may_use() -> None:
    view = LiveView(LOOPBACK, tiles="https://{s}.tiles.example.org/{z}/{x}/{y}.png")
    async with TestClient(TestServer(view.app, host="127.0.0.1")) as client:
        config = await client.get("/api/config")
        assert (await config.json())["tiles"] == "https://{s}.tiles.example.org/{z}/{x}/{y}.png"
        policy = config.headers["Content-Security-Policy"]
        assert "img-src 'self' data: https://*.tiles.example.org;" in policy
        assert "connect-src 'self'" in policy and "script-src 'self'" in policy
    view.feed.end()
