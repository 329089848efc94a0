"""The control channel: a Unix socket speaking JSON lines, for tests and the fleet launcher.

One request per line, one reply per line, any number per connection. Requests:

    {"cmd": "ping"}            -> {"ok": true, "instances": [0, 1], "ports": ..., "datagrams": ...}
    {"cmd": "state", "instance": 0}                   -> {"ok": true, "vehicles": [{...}]}
    {"cmd": "fault", "spec": "battery:30", "instance": 0}
                                           -> {"ok": true, "applied": [0], "scheduled": []}
    {"cmd": "clear", "fault": "link-loss", "instance": 0}   (link-loss | gps-loss | reject | all)
    {"cmd": "param", "name": "COM_LOW_BAT_ACT", "value": 2, "instance": 0}
                                                      -> {"ok": true, "values": {"0": 2.0}}
    {"cmd": "swap-battery", "instance": 0}                 -> {"ok": true, "swapped": [0]}
        a full battery, only while landed and disarmed (else ok false and the reason)

`instance` is optional everywhere (default: every vehicle of the process); `spec` uses the
`--fault` syntax (see mavlink_sim.faults). A bad request gets {"ok": false, "error": "..."}.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
from pathlib import Path
from typing import Any, Protocol

import structlog

log = structlog.get_logger()
MAX_LINE = 64 * 1024


class ControlError(RuntimeError):
    """The stub answered a control request with an error."""


class ControlTarget(Protocol):
    def control(self, request: dict[str, Any]) -> dict[str, Any]: ...


class ControlServer:
    """Serves `target.control(request)` on a Unix socket at `path`."""

    def __init__(self, path: str | os.PathLike[str], target: ControlTarget) -> None:
        self.path = Path(path)
        self.target = target
        self._server: asyncio.Server | None = None
        self._clients: set[asyncio.Task[None]] = set()

    async def start(self) -> None:
        if len(os.fsencode(self.path)) > 107:
            raise ValueError(
                f"control socket path is too long for a Unix socket (max 107 bytes): {self.path}"
            )
        if self.path.exists() or self.path.is_symlink():
            if self.path.is_socket():
                self.path.unlink()  # a stale socket from a killed stub
            else:
                raise FileExistsError(f"control path {self.path} exists and is not a socket")
        self._server = await asyncio.start_unix_server(
            self._serve, path=str(self.path), limit=MAX_LINE
        )

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            for task in list(self._clients):
                task.cancel()
            await asyncio.gather(*self._clients, return_exceptions=True)
            await self._server.wait_closed()
            self._server = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._clients.add(task)
        try:
            while True:
                try:
                    line = await reader.readline()
                except (ValueError, asyncio.LimitOverrunError):
                    writer.write(_line({"ok": False, "error": "request line too long"}))
                    break
                if not line:
                    break
                writer.write(_line(self._answer(line)))
                await writer.drain()
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            self._clients.discard(task)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    def _answer(self, line: bytes) -> dict[str, Any]:
        try:
            request = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            return {"ok": False, "error": f"not JSON: {exc}"}
        if not isinstance(request, dict) or not isinstance(request.get("cmd"), str):
            return {"ok": False, "error": 'a request is an object with a "cmd" string'}
        try:
            return self.target.control(request)
        except (ValueError, KeyError, TypeError) as exc:
            log.warning("control_request_rejected", request=request, error=str(exc))
            return {"ok": False, "error": str(exc)}


def _line(obj: dict[str, Any]) -> bytes:
    return (json.dumps(obj, allow_nan=False, default=str) + "\n").encode()


def send(
    path: str | os.PathLike[str], command: dict[str, Any], timeout_s: float = 5.0
) -> dict[str, Any]:
    """Send one request and return the reply (blocking; do not call from an event loop)."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(os.fspath(path))
        sock.sendall(_line(command))
        data = b""
        while not data.endswith(b"\n"):
            chunk = sock.recv(65536)
            if not chunk:
                raise ConnectionError("control channel closed before replying")
            data += chunk
    reply: dict[str, Any] = json.loads(data)
    return reply


async def request(
    path: str | os.PathLike[str], command: dict[str, Any], timeout_s: float = 5.0
) -> dict[str, Any]:
    """`send` for asyncio code."""

    async def exchange() -> dict[str, Any]:
        reader, writer = await asyncio.open_unix_connection(os.fspath(path), limit=MAX_LINE * 16)
        try:
            writer.write(_line(command))
            await writer.drain()
            line = await reader.readline()
            if not line:
                raise ConnectionError("control channel closed before replying")
            reply: dict[str, Any] = json.loads(line)
            return reply
        finally:
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    return await asyncio.wait_for(exchange(), timeout_s)


def _checked(reply: dict[str, Any]) -> dict[str, Any]:
    if not reply.get("ok"):
        raise ControlError(str(reply.get("error", reply)))
    return reply


def inject(path: str | os.PathLike[str], spec: str, instance: int | None = None) -> dict[str, Any]:
    """Inject a fault (the `--fault` syntax); raises ControlError when it is refused."""
    return _checked(send(path, _with_instance({"cmd": "fault", "spec": spec}, instance)))


def clear(path: str | os.PathLike[str], fault: str, instance: int | None = None) -> dict[str, Any]:
    return _checked(send(path, _with_instance({"cmd": "clear", "fault": fault}, instance)))


def state(path: str | os.PathLike[str], instance: int | None = None) -> list[dict[str, Any]]:
    """Snapshots of the vehicles (one, or every vehicle of the process)."""
    vehicles: list[dict[str, Any]] = _checked(
        send(path, _with_instance({"cmd": "state"}, instance))
    )["vehicles"]
    return vehicles


def set_param(
    path: str | os.PathLike[str], name: str, value: float, instance: int | None = None
) -> dict[str, Any]:
    return _checked(
        send(path, _with_instance({"cmd": "param", "name": name, "value": value}, instance))
    )


def swap_battery(path: str | os.PathLike[str], instance: int | None = None) -> dict[str, Any]:
    """Swap in a full battery; ControlError with the reason when a vehicle is not landed
    and disarmed."""
    return _checked(send(path, _with_instance({"cmd": "swap-battery"}, instance)))


def _with_instance(command: dict[str, Any], instance: int | None) -> dict[str, Any]:
    if instance is not None:
        command["instance"] = instance
    return command
