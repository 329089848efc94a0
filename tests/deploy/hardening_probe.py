"""Runs as the agent's unit would (same sandbox, same user) and exercises what the agent needs.

Started by tests/deploy/test_hardening.py inside a container booted by systemd, in place of
`pvswarm agent`. With PROBE_MODE=steady it only acts like a healthy agent (READY, STATUS,
STOPPING on SIGTERM). Otherwise, first run: load and drive MAVSDK (ctypes callbacks), Zenoh
(Rust, tokio, interface enumeration), OpenCV and SQLite under every restriction of the unit,
report READY, then block the event loop so systemd's watchdog must kill it. Second run
(after systemd's restart): report READY and STOPPING and exit 0. Results go to
$STATE_DIRECTORY/probe.json.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import mmap
import os
import signal
import socket
import sqlite3
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"

from agent.service.notify import SystemdNotifier
from fleetsim.ports import free_loopback_port

STATE = Path(os.environ.get("STATE_DIRECTORY", "/var/lib/pvswarm"))
RESULTS = STATE / "probe.json"


def heartbeats(port: int, stop: threading.Event) -> None:
    """A minimal PX4-looking vehicle: HEARTBEAT at 10 Hz to MAVSDK's udpin port."""
    from pymavlink import mavutil

    link = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
    )
    mav = mavutil.mavlink
    while not stop.is_set():
        link.mav.heartbeat_send(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mav.MAV_STATE_STANDBY,
        )
        time.sleep(0.1)
    link.close()


async def check_mavsdk() -> str:
    from mavsdk.asyncio import Configuration, Mavsdk

    port = free_loopback_port()
    stop = threading.Event()
    sender = threading.Thread(target=heartbeats, args=(port, stop), daemon=True)
    async with Mavsdk(Configuration.create_manual(245, 190, True)) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        sender.start()
        try:
            system = await mavsdk.first_autopilot(timeout_s=20.0)
            if system is None:
                raise RuntimeError("MAVSDK saw no autopilot")
            if not await system.is_connected():
                raise RuntimeError("MAVSDK found the autopilot but says it is not connected")
            sysid = await system.get_system_id()
        finally:
            stop.set()
            sender.join()
    return f"autopilot sysid {sysid} connected (ctypes callbacks ran)"


async def check_zenoh() -> str:
    import zenoh

    loop = asyncio.get_running_loop()
    got: asyncio.Future[str] = loop.create_future()
    alive: asyncio.Future[str] = loop.create_future()
    port = free_loopback_port()

    def config(**endpoints: list[str]) -> zenoh.Config:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("transport/link/tx/lease", "1000")
        for key, value in endpoints.items():
            cfg.insert_json5(f"{key}/endpoints", json.dumps(value))
        return cfg

    def settle(fut: asyncio.Future[str], value: str) -> Callable[[], None]:
        return lambda: None if fut.done() else fut.set_result(value)

    # Listening on the wildcard address makes Zenoh enumerate interfaces (netlink).
    a = zenoh.open(config(listen=[f"tcp/0.0.0.0:{port}"]))
    b = zenoh.open(config(connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        sub = a.declare_subscriber(
            "probe/hello",
            lambda s: loop.call_soon_threadsafe(settle(got, s.payload.to_string())),
        )
        watch = a.liveliness().declare_subscriber(
            "probe/alive/**",
            lambda s: loop.call_soon_threadsafe(settle(alive, str(s.key_expr))),
            history=True,
        )
        token = b.liveliness().declare_token("probe/alive/b")
        key = await asyncio.wait_for(alive, 20)
        for _ in range(200):
            b.put("probe/hello", "hi")
            with contextlib.suppress(TimeoutError):
                payload = await asyncio.wait_for(asyncio.shield(got), 0.1)
                break
        else:
            raise RuntimeError("no Zenoh sample arrived")
        locators = [str(loc) for loc in a.info.locators()] if hasattr(a.info, "locators") else []
        token.undeclare()
        watch.undeclare()
        sub.undeclare()
    finally:
        b.close()
        a.close()
    return f"sample {payload!r}, liveliness {key}, locators {locators}"


def check_opencv() -> str:
    import cv2
    import numpy as np

    frame = np.random.default_rng(1).integers(0, 255, (512, 640), dtype=np.uint8)
    score = float(cv2.Laplacian(cv2.GaussianBlur(frame, (3, 3), 0), cv2.CV_32F).var())
    return f"laplacian variance {score:.1f}, threads {cv2.getNumThreads()}"


def check_sqlite() -> str:
    db = sqlite3.connect(STATE / "probe.sqlite")
    mode = db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
    db.execute("CREATE TABLE IF NOT EXISTS t (x)")
    db.execute("INSERT INTO t VALUES (1)")
    db.commit()
    db.close()
    return f"journal_mode {mode}"


def check_sandbox() -> str:
    facts = []
    for path in ("/etc/pvswarm/probe-write", "/opt/pvswarm-probe-write"):
        try:
            Path(path).write_text("x")
            facts.append(f"{path} WRITABLE")
        except OSError as exc:
            facts.append(f"{path} {exc.strerror}")
    try:
        facts.append(f"/home visible entries {len(list(Path('/home').iterdir()))}")
    except OSError as exc:
        facts.append(f"/home {exc.strerror}")
    try:
        socket.socket(socket.AF_PACKET, socket.SOCK_RAW).close()
        facts.append("AF_PACKET ALLOWED")
    except OSError as exc:
        facts.append(f"AF_PACKET {exc.strerror}")
    try:
        mmap.mmap(-1, 4096, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC).close()
        facts.append("W+X mmap ALLOWED")
    except OSError as exc:
        facts.append(f"W+X mmap {exc.strerror}")
    try:
        os.sched_setaffinity(0, os.sched_getaffinity(0))
        facts.append("sched_setaffinity ALLOWED")
    except OSError as exc:
        facts.append(f"sched_setaffinity {exc.strerror}")
    facts.append(f"uid {os.getuid()} groups {sorted(os.getgroups())}")
    return "; ".join(facts)


async def first_run(notifier: SystemdNotifier, results: dict[str, Any]) -> None:
    for name, check in (("mavsdk", check_mavsdk), ("zenoh", check_zenoh)):
        notifier.status(f"probing {name}")
        try:
            results[name] = await check()
        except Exception:
            results[name] = "FAILED " + traceback.format_exc()
    for name, sync_check in (("opencv", check_opencv), ("sqlite", check_sqlite),
                             ("sandbox", check_sandbox)):
        try:
            results[name] = sync_check()
        except Exception:
            results[name] = "FAILED " + traceback.format_exc()
    results["watchdog_interval"] = notifier.watchdog_interval
    RESULTS.write_text(json.dumps(results, indent=1))
    notifier.ready("probe ran; blocking the event loop")
    await asyncio.sleep(1.0)
    if notifier.enabled:
        time.sleep(600)  # noqa: ASYNC251 - blocks the loop on purpose: systemd must step in


async def steady(notifier: SystemdNotifier) -> int:
    """Behave like a healthy agent: READY, a status line, STOPPING and exit 0 on SIGTERM."""
    stop = asyncio.Event()
    asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
    notifier.status("connecting to autopilot")
    notifier.ready()
    notifier.status("inspecting 12/30")
    await stop.wait()
    notifier.stopping("landing")
    (STATE / "steady-stopped").write_text("stopped on SIGTERM")
    return 0


async def main() -> int:
    notifier = SystemdNotifier.from_environment()
    async with notifier:
        if os.environ.get("PROBE_MODE") == "steady":
            return await steady(notifier)
        if RESULTS.exists():
            results = json.loads(RESULTS.read_text())
            results["second_run"] = {"notify": notifier.enabled, "pid": os.getpid()}
            RESULTS.write_text(json.dumps(results, indent=1))
            notifier.ready("second run")
            await asyncio.sleep(1.0)
            notifier.stopping("probe done")
            (STATE / "probe-done").write_text("done")
            return 0
        await first_run(notifier, {"first_pid": os.getpid(), "notify": notifier.enabled})
    return 1


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
