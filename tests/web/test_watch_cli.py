"""`pvswarm mission watch`: joins over real Zenoh (loopback) as a listening operator, serves the
page, asks for the token it printed when told to, and never sends the fleet a command."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import socket
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import aiohttp
import pytest

from agent.messages import AGENT_MESSAGES, DroneStatus
from fleetsim.ports import free_loopback_port
from swarmlink import SwarmLinkConfig, SwarmLinkNode
from tests.web.support import status

SECRET = "0123456789abcdef0123456789abcdef"


@contextlib.asynccontextmanager
async def drone(port: int) -> AsyncIterator[tuple[SwarmLinkNode, list[str]]]:
    """A drone node that reports its status five times a second and records what it hears."""
    node = SwarmLinkNode(SwarmLinkConfig(
        drone_id="1", fleet_id="plant", fleet_secret=SECRET.encode(),
        listen=(f"tcp/127.0.0.1:{port}",)))
    heard: list[str] = []
    client = node.client()
    for kind in AGENT_MESSAGES:
        if kind is not DroneStatus:
            client.register(kind, lambda msg, _s: heard.append(type(msg).TYPE))

    async def report() -> None:
        while True:
            client.forward(DroneStatus, status("1", "", heading_deg=180.0, in_air=False))
            await asyncio.sleep(0.2)

    async with node:
        task = asyncio.create_task(report())
        try:
            yield node, heard
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task


async def test_watch_serves_the_fleet_behind_its_token(tmp_path: Path) -> None:
    zenoh_port, http_port = free_loopback_port(), free_loopback_port()
    (tmp_path / "fleet.key").write_text(SECRET)
    (tmp_path / "fleet.key").chmod(0o600)
    config = tmp_path / "operator.toml"
    config.write_text(f'fleet_id = "plant"\nfleet_secret_file = "fleet.key"\n[swarmlink]\n'
                      f"connect = {json.dumps([f'tcp/127.0.0.1:{zenoh_port}'])}\n")
    async with drone(zenoh_port) as (_node, heard):
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "pvswarm", "--log-format", "json", "mission", "watch",
            "--config", str(config), "--http", f"127.0.0.1:{http_port}", "--require-token",
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
        try:
            assert proc.stdout is not None
            first = (await asyncio.wait_for(proc.stdout.readline(), 60)).decode()
            assert "live view of fleet plant: http://127.0.0.1:" in first
            url = first.split(": ", 1)[1].strip()
            token = url.split("token=", 1)[1]
            base = f"http://127.0.0.1:{http_port}"
            async with aiohttp.ClientSession() as session:
                async with session.get(f"{base}/api/state") as refused:
                    assert refused.status == 401
                drones: list[dict[str, object]] = []
                for _ in range(100):
                    async with session.get(f"{base}/api/state",
                                           params={"token": token}) as answer:
                        assert answer.status == 200
                        drones = (await answer.json())["drones"]
                    if drones and drones[0]["link"] == "ok":
                        break
                    await asyncio.sleep(0.1)
                assert [(d["id"], d["heading"], d["state"]) for d in drones] == [
                    ("1", 180.0, "inspecting 1/3")]
            proc.send_signal(signal.SIGINT)
            assert await asyncio.wait_for(proc.wait(), 20) == 0
            out = (await proc.stdout.read()).decode()
            assert token not in out  # printed once
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
    assert "mission.start" not in heard and "mission.abort" not in heard


@pytest.mark.parametrize(("args", "why"), [
    (["--http", "::1:8470"], "--http"),
    (["--plan", "no-such-plan.geojson"], "no-such-plan.geojson"),
])
async def test_watch_refuses_a_bad_address_or_plan(tmp_path: Path, args: list[str],
                                                   why: str) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "pvswarm", "mission", "watch", "--config", str(tmp_path / "x"),
        *args, cwd=tmp_path, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    _, err = await asyncio.wait_for(proc.communicate(), 30)
    assert proc.returncode == 2
    assert why in err.decode()


@pytest.mark.parametrize("taken", [True, False])
async def test_sim_refuses_a_web_address_it_cannot_serve(tmp_path: Path, taken: bool) -> None:
    port = free_loopback_port()
    with socket.socket() as holder:
        if taken:
            holder.bind(("127.0.0.1", port))
            holder.listen()
        web = f"127.0.0.1:{port}" if taken else f"127.0.0.1:{port}0000"
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "pvswarm", "sim", "--drones", "1", "--waypoints", "2",
            "--out", str(tmp_path), "--web", web,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
        _, err = await asyncio.wait_for(proc.communicate(), 60)
    assert proc.returncode == 2
    assert ("cannot serve the live view" if taken else "port must be") in err.decode()
    assert not (tmp_path / "fleet").exists()
