"""A process without the fleet secret cannot keep a dead drone in its peers' membership: it can
copy the drone's liveliness token and replay every frame the drone sent, over real Zenoh
processes, and the drone is still lost within its lease plus one heartbeat interval."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest

from tests.support import ProcessGroup
from tests.swarmlink.fleet import ZenohFleet
from tests.swarmlink.test_behaviour import dropped

pytestmark = pytest.mark.slow

LEASE_S = 1.0
BEAT_S = LEASE_S / 4
SCHEDULING_SLACK_S = 0.75  # a loaded 2-core machine: timers and pipes run late


async def test_a_copied_token_and_replayed_frames_do_not_keep_a_killed_drone_alive(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    fleet = ZenohFleet(procs, tmp_path)
    try:
        for drone in ("d1", "d2"):
            await fleet.add(drone, lease_ms=int(LEASE_S * 1000))
        await fleet.until_peers("d1", {"d2"})
        await fleet.start_capture()
        copies = await fleet.copy_tokens()
        assert any("/alive/d2/" in key for key in copies), copies
        await fleet.note("d2", "before the end")
        await fleet.until("d1", lambda s: s["notes"] == [["d2", "before the end"]])
        await asyncio.sleep(2 * BEAT_S)  # the rogue records some heartbeats too

        killed_at = time.time()
        await fleet.kill("d2")
        for _ in range(3):
            await fleet.replay()
            await asyncio.sleep(BEAT_S)
        summary = await fleet.until("d1", lambda s: "d2" not in s["peers"], timeout_s=10)
        lost_at = next(t for kind, peer, t in summary["events"] if (kind, peer) == ("lost", "d2"))
        assert lost_at - killed_at < LEASE_S + BEAT_S + SCHEDULING_SLACK_S

        await fleet.add("d3", lease_ms=int(LEASE_S * 1000))  # never saw d2: a restarted receiver
        await fleet.until_peers("d3", {"d1"})
        late = await fleet.replay_until("d3", lambda s: dropped(s, "unverified") >= 1)
        await fleet.replay()
        await asyncio.sleep(3 * BEAT_S)
        for drone in ("d1", "d3"):
            summary = await fleet.summary(drone)
            assert "d2" not in summary["peers"]
            assert [e[:2] for e in summary["events"] if e[1] == "d2"] in (
                [["joined", "d2"], ["lost", "d2"]], [])
        assert late["notes"] == []
    finally:
        await fleet.close()
