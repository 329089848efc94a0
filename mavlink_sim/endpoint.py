"""The UDP edge of one vehicle: bytes from the socket into its Autopilot, replies back out.

PX4 SITL convention: the vehicle sends from its local port to 127.0.0.1:<remote port>, one
MAVLink message per datagram. Only loopback is spoken to: datagrams from any other address
are dropped, and the destination is fixed, never learnt from the traffic.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import cast

import structlog

from mavlink_sim import wire
from mavlink_sim.autopilot import Autopilot
from mavlink_sim.commands import Outgoing
from mavlink_sim.dialect import mavlink
from mavlink_sim.telemetry import Now

LOOPBACK = "127.0.0.1"
log = structlog.get_logger()


class VehicleEndpoint(asyncio.DatagramProtocol):
    """Decodes datagrams for one Autopilot and sends what it returns to the remote port."""

    def __init__(self, autopilot: Autopilot, remote_port: int, now: Callable[[], Now]) -> None:
        self.autopilot = autopilot
        self.remote = (LOOPBACK, remote_port)
        self._now = now
        self._rx = _parser()
        self._tx: dict[int, mavlink.MAVLink] = {}  # one sender (sequence numbers) per component
        self.pack_stats = wire.PackStats()
        self.transport: asyncio.DatagramTransport | None = None
        self.sent = 0
        self.received = 0

    @property
    def local_port(self) -> int:
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        if addr[0] != LOOPBACK:
            log.warning("datagram_dropped", reason="not from loopback", source=str(addr[0]))
            return
        try:
            messages = self._rx.parse_buffer(data) or []
        except Exception as exc:  # a malformed frame must never take the vehicle down
            self.autopilot.note_bad_frame(f"{type(exc).__name__}: {exc}")
            messages = []
        if self._rx.buf_index < len(self._rx.buf):
            # A datagram holds whole frames: a partial one left over is junk, not a prefix
            # of the next datagram (which would otherwise be swallowed into it).
            self.autopilot.note_bad_frame("truncated frame")
            self._rx = _parser()
        now = self._now()
        for msg in messages:
            self.received += 1
            if msg.get_type() == "BAD_DATA":
                self.autopilot.note_bad_frame(str(getattr(msg, "reason", "bad data")))
                continue
            try:
                replies = self.autopilot.receive(
                    msg, (msg.get_srcSystem(), msg.get_srcComponent()), now
                )
            except Exception:
                log.exception("message_handling_failed", msg_type=msg.get_type())
                continue
            self.send(replies)

    def send(self, outgoing: list[Outgoing]) -> None:
        transport = self.transport
        if transport is None or transport.is_closing():
            return
        for compid, msg in outgoing:
            mav = self._tx.get(compid)
            if mav is None:
                mav = mavlink.MAVLink(None, srcSystem=self.autopilot.sysid, srcComponent=compid)
                self._tx[compid] = mav
            frame = wire.pack(msg, mav, self.pack_stats)
            if frame is None:
                log.error("send_failed", msg_type=msg.get_type(), reason="cannot be packed")
                continue
            transport.sendto(frame, self.remote)
            self.sent += 1

    def error_received(self, exc: Exception) -> None:
        # Nobody listening on the remote port yet (ICMP port unreachable): expected before
        # the ground station starts, exactly as with PX4 SITL.
        log.debug("udp_error", error=str(exc))


def _parser() -> mavlink.MAVLink:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser
