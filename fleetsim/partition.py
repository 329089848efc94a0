"""Network partitions for the simulation: every drone-to-drone Zenoh link goes through a small
TCP relay on loopback that the launcher can black-hole.

A black-holed link carries nothing but stays open, as a radio link out of range does:
peers are then lost when the lease of the silent side runs out, not at once. Healing
closes the dead connections; Zenoh's connect retries then open fresh ones. (Zenoh's
gossip is turned off in partitioned runs, so no drone learns a way around the relays.)
The switch needs only each drone's listen port, so the partition benchmark uses it too.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Collection, Mapping

import structlog

from fleetsim.ports import free_loopback_port

log = structlog.get_logger(__name__)
CHUNK = 65536


class _Relay:
    """One direction-agnostic relay from `port` to the listening drone's Zenoh port."""

    def __init__(self, dialer: str, listener: str, port: int, target_port: int) -> None:
        self.dialer = dialer
        self.pair = frozenset((dialer, listener))
        self.port = port
        self.target_port = target_port
        self.open = True
        self.server: asyncio.Server | None = None
        self.connections: set[tuple[asyncio.StreamWriter, asyncio.StreamWriter | None]] = set()
        self.tasks: set[asyncio.Task[None]] = set()

    async def start(self) -> None:
        self.server = await asyncio.start_server(self._accept, "127.0.0.1", self.port)

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if not self.open:  # a link out of range: the handshake goes nowhere
            entry = (writer, None)
            self.connections.add(entry)
            with contextlib.suppress(ConnectionError):
                while await reader.read(CHUNK):
                    pass
            self.connections.discard(entry)
            writer.close()
            return
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target_port)
        except OSError:
            writer.close()
            return
        entry2 = (writer, up_writer)
        self.connections.add(entry2)
        pumps = [asyncio.ensure_future(self._pump(reader, up_writer)),
                 asyncio.ensure_future(self._pump(up_reader, writer))]
        await asyncio.wait(pumps, return_when=asyncio.FIRST_COMPLETED)
        for pump in pumps:
            pump.cancel()
        self.connections.discard(entry2)
        for w in (writer, up_writer):
            w.close()

    async def _pump(self, src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        with contextlib.suppress(ConnectionError, asyncio.CancelledError):
            while data := await src.read(CHUNK):
                if self.open:  # while cut, bytes vanish: silence, not a closed link
                    dst.write(data)
                    await dst.drain()

    def reset(self) -> None:
        """Close every connection (used on heal so Zenoh reconnects afresh)."""
        for down, up in list(self.connections):
            down.close()
            if up is not None:
                up.close()
        self.connections.clear()

    async def stop(self) -> None:
        self.reset()
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()


class PartitionSwitch:
    """Relays for every pair of drones; `split(groups)` cuts the links between groups.

    `listen_ports` maps each drone to the loopback port its Zenoh node listens on, in the
    fleet's order: each drone dials the drones before it, through their relays.
    """

    def __init__(self, listen_ports: Mapping[str, int]) -> None:
        self.drones = list(listen_ports)
        self.relays: list[_Relay] = []
        for j, dialer in enumerate(self.drones):
            for listener in self.drones[:j]:
                self.relays.append(_Relay(dialer, listener, free_loopback_port(),
                                          listen_ports[listener]))

    def connect_map(self) -> dict[str, list[str]]:
        """The endpoints each drone dials: its lower-numbered peers' relays."""
        dial: dict[str, list[str]] = {d: [] for d in self.drones}
        for relay in self.relays:
            dial[relay.dialer].append(f"tcp/127.0.0.1:{relay.port}")
        return dial

    async def start(self) -> None:
        for relay in self.relays:
            await relay.start()

    def split(self, groups: Collection[Collection[str]]) -> None:
        group_of = {d: i for i, g in enumerate(groups) for d in g}
        for relay in self.relays:
            a, b = tuple(relay.pair)
            relay.open = group_of.get(a) == group_of.get(b)
        log.warning("partition", groups=[sorted(g) for g in groups])

    def heal(self) -> None:
        for relay in self.relays:
            if not relay.open:
                relay.open = True
                relay.reset()
        log.warning("partition_healed")

    async def stop(self) -> None:
        for relay in self.relays:
            await relay.stop()
