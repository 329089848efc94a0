"""The live view's HTTP side (aiohttp, on the operator's own event loop): the page and its
assets from the package, `GET /api/state`, `GET /api/schema`, the event stream
`GET /api/stream`, `GET /api/config` (the tile URL, if any) and the rejected captures'
thumbnails.

`LiveView` ties it to an operator link: `attach(op)` feeds the picture from what the link
hears, `watching(op)` does so for the life of a block and ends the stream when it closes.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Mapping
from importlib import resources
from typing import Any

import msgspec
import structlog
from aiohttp import web

from agent.kb.facts import Facts
from agent.kb.state import MissionState
from agent.messages import DroneStatus, RejectThumbnail
from ground.operator_link import OperatorLink
from ground.web.access import AccessGuard, Bind
from ground.web.feed import Feed
from ground.web.model import FleetPicture, Heard
from ground.web.plant import PlantSource, points_only
from ground.web.schema import EventKind, json_schema
from swarmlink import MembershipEvent

log = structlog.get_logger(__name__)

ASSETS = {"index.html": "text/html", "app.js": "text/javascript", "style.css": "text/css"}
SHUTDOWN_S = 2.0
EMPTY_THUMBNAILS: Mapping[str, RejectThumbnail] = {}


def _asset(name: str) -> bytes:
    return resources.files("ground.web").joinpath("static", name).read_bytes()


class LiveView:
    """The page and its API for one operator link, served at `bind`."""

    def __init__(self, bind: Bind, *, fleet_id: str = "", max_attempts: int = 3,
                 require_token: bool = False, tiles: str | None = None,
                 plant: PlantSource = points_only) -> None:
        self.bind = bind
        self.guard = AccessGuard.for_bind(bind, require_token=require_token)
        self.tiles = tiles
        self.picture = FleetPicture(fleet_id, max_attempts, plant)
        self.feed = Feed(self.picture, self._heard)
        self._link: OperatorLink | None = None
        self._empty = MissionState()
        self._assets = {name: _asset(name) for name in ASSETS}
        self._runner: web.AppRunner | None = None
        self._ticker: asyncio.Task[None] | None = None
        self._streams: set[web.StreamResponse] = set()
        self.app = self._build_app()

    # -- the operator link ------------------------------------------------------------------

    def _heard(self) -> Heard:
        link = self._link
        if link is None:
            return Heard(self._empty, frozenset(), EMPTY_THUMBNAILS)
        return Heard(link.kb.state, link.drones, link.thumbnails)

    def attach(self, link: OperatorLink) -> None:
        """Follow `link` from now on (its current state first)."""
        if not self.picture.fleet_id:
            self.picture.fleet_id = link.node.config.fleet_id
        now = time.time()
        state = link.kb.state
        if state.spec is not None:
            self.picture.facts(state.facts(), state, now)
        for drone_id, status in link.statuses.items():
            self.picture.status(status, drone_id, now)
        for peer in sorted(link.drones):
            self.picture.membership(MembershipEvent("joined", peer), now)
        link.client.register(DroneStatus, self._on_status)
        link.client.on_membership(self._on_membership)
        link.kb.on_change(self._on_facts)
        self._link = link

    def _on_status(self, msg: DroneStatus, sender: str) -> None:
        if not self.feed.ended:
            self.picture.status(msg, sender, time.time())

    def _on_membership(self, event: MembershipEvent) -> None:
        if not self.feed.ended:
            self.picture.membership(event, time.time())

    def _on_facts(self, new: Facts) -> None:
        if not self.feed.ended and self._link is not None:
            self.picture.facts(new, self._link.kb.state, time.time())

    def note(self, kind: EventKind, text: str, drone_id: str | None = None,
             at: float | None = None) -> None:
        """Add an event the fleet's messages do not carry (e.g. a simulated fault)."""
        self.picture.note(time.time() if at is None else at, kind, text, drone_id)

    @contextlib.asynccontextmanager
    async def watching(self, link: OperatorLink) -> AsyncIterator[None]:
        """Follow `link` inside the block; on leaving it, the page gets the final state."""
        self.attach(link)
        try:
            yield
        finally:
            self.feed.end()

    # -- serving ----------------------------------------------------------------------------

    async def start(self) -> str:
        """Serve; returns the URL to open (with the token when one is needed)."""
        self._runner = web.AppRunner(self.app, access_log=None, shutdown_timeout=SHUTDOWN_S)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.bind.host, self.bind.port)
        try:
            await site.start()
        except OSError:
            await self._runner.cleanup()
            self._runner = None
            raise
        self._ticker = asyncio.create_task(self.feed.run(), name="live-view-feed")
        url = self.bind.url(self.guard.token)
        log.info("live_view_serving", bind=f"{self.bind.host}:{self.bind.port}",
                 token_required=self.guard.token is not None)
        return url

    async def stop(self) -> None:
        self.feed.end()
        if self._ticker is not None:
            self._ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._ticker
            self._ticker = None
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    async def __aenter__(self) -> LiveView:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.stop()

    def _build_app(self) -> web.Application:
        app = web.Application(middlewares=[self.guard.middleware, self._headers])
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/api/state", self._state)
        app.router.add_get("/api/schema", self._schema)
        app.router.add_get("/api/config", self._config)
        app.router.add_get("/api/stream", self._stream)
        app.router.add_get("/api/thumbnails/{capture_id}.jpg", self._thumbnail)
        return app

    @web.middleware
    async def _headers(self, request: web.Request, handler: Any) -> web.StreamResponse:
        response: web.StreamResponse = await handler(request)
        if not response.prepared:
            _secure(response, self.tiles)
        return response

    async def _index(self, _request: web.Request) -> web.Response:
        return _bytes(self._assets["index.html"], ASSETS["index.html"])

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name not in ASSETS or name == "index.html":
            raise web.HTTPNotFound()
        return _bytes(self._assets[name], ASSETS[name])

    async def _state(self, _request: web.Request) -> web.Response:
        return _bytes(msgspec.json.encode(self.feed.document()), "application/json")

    async def _schema(self, _request: web.Request) -> web.Response:
        return _bytes(msgspec.json.encode(json_schema()), "application/json")

    async def _config(self, _request: web.Request) -> web.Response:
        """How the page should draw: the tile URL template, if any."""
        return _bytes(msgspec.json.encode({"tiles": self.tiles}), "application/json")

    async def _thumbnail(self, request: web.Request) -> web.Response:
        capture_id = request.match_info["capture_id"]
        thumb = self._heard().thumbnails.get(capture_id)
        if thumb is None:
            raise web.HTTPNotFound(text="no thumbnail for that capture\n")
        return _bytes(thumb.jpeg, "image/jpeg")

    async def _stream(self, request: web.Request) -> web.StreamResponse:
        response = web.StreamResponse(headers={
            "Content-Type": "text/event-stream", "Cache-Control": "no-store",
            "X-Accel-Buffering": "no",
        })
        _secure(response, self.tiles)
        await response.prepare(request)
        queue = self.feed.subscribe()
        try:
            while (chunk := await queue.get()) is not None:
                await response.write(chunk)
        except (ConnectionResetError, ConnectionError):
            pass  # the page went away; its browser reconnects if it is still open
        finally:
            self.feed.unsubscribe(queue)
        with contextlib.suppress(ConnectionError):
            await response.write_eof()
        return response


def _bytes(body: bytes, content_type: str) -> web.Response:
    return web.Response(body=body, content_type=content_type,
                        headers={"Cache-Control": "no-store"})


def _secure(response: web.StreamResponse, tiles: str | None) -> None:
    """Everything from this server; images also from the tile server when one is set."""
    tile_origin = ""
    if tiles:
        scheme, _, rest = tiles.partition("://")
        host = rest.split("/", 1)[0].replace("{s}", "*")
        tile_origin = f" {scheme}://{host}" if host else ""
    response.headers.setdefault(
        "Content-Security-Policy",
        f"default-src 'self'; img-src 'self' data:{tile_origin}; style-src 'self'; "
        "script-src 'self'; connect-src 'self'; frame-ancestors 'none'",
    )
    response.headers.setdefault("X-Content-Type-Options", "nosniff")
    response.headers.setdefault("Referrer-Policy", "no-referrer")
