"""Who may see the live view. Bound to loopback it is this machine's alone and needs nothing;
bound to any other address (the crew's Wi-Fi) every request must carry the access token
generated at start: `?token=` in the URL (the page then keeps it in a cookie), or an
`Authorization: Bearer` header for scripts. Without it: 401; with a wrong one: 403.

On loopback the `Host` header must name loopback too, so a web page elsewhere cannot reach
the view through a DNS name that points at 127.0.0.1.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from aiohttp import web

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8470
TOKEN_PARAM = "token"
TOKEN_COOKIE = "pvswarm_view"
TOKEN_BYTES = 24
LOOPBACK_NAMES = frozenset({"localhost"})

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and `localhost`; a host name or 0.0.0.0 is not."""
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class Bind:
    host: str
    port: int

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)

    def url(self, token: str | None = None) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        query = f"/?{TOKEN_PARAM}={token}" if token else "/"
        return f"http://{host}:{self.port}{query}"


def parse_bind(text: str) -> Bind:
    """`HOST:PORT`, `[V6]:PORT`, `:PORT` or `PORT` (host 127.0.0.1); ValueError if malformed."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "", text
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(f"{text!r}: write an IPv6 address in brackets, e.g. [::1]:{port_text}")
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"{text!r}: the port must be a number in 1..65535")
    return Bind(host or DEFAULT_HOST, int(port_text))


class AccessGuard:
    """Checks every request; `token` None: open (loopback only)."""

    def __init__(self, bind: Bind, token: str | None) -> None:
        self.bind = bind
        self.token = token

    @classmethod
    def for_bind(cls, bind: Bind, *, require_token: bool = False) -> AccessGuard:
        """Open on loopback unless `require_token`; anywhere else with a fresh token."""
        needed = require_token or not bind.loopback
        return cls(bind, secrets.token_urlsafe(TOKEN_BYTES) if needed else None)

    def verdict(self, request: web.Request) -> tuple[int, str, bool]:
        """(HTTP status, why, whether to set the token cookie); 200 lets it through."""
        if self.token is None:
            if not is_loopback(_host_name(request.host or "")):
                return 403, "this view answers only to a loopback host name", False
            return 200, "", False
        offered = request.query.get(TOKEN_PARAM)
        from_query = offered is not None
        if offered is None:
            auth = request.headers.get("Authorization", "")
            if auth.startswith("Bearer "):
                offered = auth.removeprefix("Bearer ").strip()
        if offered is None:
            offered = request.cookies.get(TOKEN_COOKIE)
        if not offered:
            return 401, "an access token is required: open the URL printed at start", False
        if not hmac.compare_digest(offered.encode(), self.token.encode()):
            return 403, "wrong access token", False
        return 200, "", from_query

    @web.middleware
    async def middleware(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        status, why, set_cookie = self.verdict(request)
        if status != 200:
            headers = {"WWW-Authenticate": "Bearer"} if status == 401 else {}
            return web.Response(status=status, text=why + "\n", headers=headers)
        response = await handler(request)
        if set_cookie and self.token is not None and not response.prepared:
            response.set_cookie(TOKEN_COOKIE, self.token, httponly=True, samesite="Strict",
                                path="/")
        return response


def _host_name(host: str) -> str:
    """The name in a Host header: `[::1]:80` -> `::1`, `localhost:80` -> `localhost`."""
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host
