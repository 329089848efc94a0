"""Partition benchmark: how fast a split fleet agrees again once the link is back, and what a
partition costs a mission under each policy. Baselines are measured in the same run.

1. Merge on reconnect: five real Zenoh nodes (in this process, loopback) with the agent's
   knowledge base and mission sync, wired through the simulation's partition relays. The
   fleet splits 3|2, each side records facts of its own (an auction's assignments,
   inspections), then the link is restored; timed from the restore to every node seeing
   every peer again, and to every knowledge base holding one digest. Repeated; median, max.
2. Missions: `pvswarm sim` (5 drones, 30 waypoints, real agents and stub autopilots) without
   a partition (the baseline), then split 1,2,3|4,5 at 30 % for 60 simulated seconds under
   each policy, and once more for a partition longer than the conservative grace; the
   baseline runs again at the end. Extra distance flown is against the baseline (routes are
   deterministic); mission time against the mean of the two baseline runs, whose spread
   shows how much of a time difference is machine load. Duplicates, merge conflicts and
   the merge delay come from each run's summary.
3. Real links (root and iproute2 only): five drone hosts in network namespaces
   (tests/partition/netns.py), split 3|2 by taking the link between their bridges down;
   timed from the cut until each host sees only its own side (fastest and slowest host),
   and from the restore until every host sees every other and holds one digest. With
   Zenoh gossip off (as the simulation's partitioned runs) and on (as the field examples).
"""

from __future__ import annotations

import asyncio
import json
import secrets
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agent.kb.facts import AssignmentFact, AuctionRecord, Facts, InspectionFact, MissionSpec
from agent.kb.store import KnowledgeBase
from agent.sync import MissionSync
from auction.registry import DEFAULT_PLUGIN
from fleetsim.partition import PartitionSwitch
from fleetsim.ports import free_loopback_port
from ground.pv_layout import pv_plant_layout
from swarmlink import SwarmLinkConfig, SwarmLinkNode

DRONES = ("1", "2", "3", "4", "5")
SIDES = ({"1", "2", "3"}, {"4", "5"})
TRIALS = 5
FACTS_PER_SIDE = 20
SIM = ["--drones", "5", "--waypoints", "30", "--speedup", "10", "--seed", "0"]
SPLIT = "1,2,3|4,5@0.3:60"


async def _until(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Wait until `condition()` holds (polled every 5 ms); a timeout is an error, never a
    figure."""
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > timeout_s:
            raise TimeoutError(f"no {what} within {timeout_s:g} s")
        await asyncio.sleep(0.005)


def _side_facts(spec: MissionSpec, side: set[str], trial: int) -> Facts:
    """What one side does while apart: an auction over all the work, a few captures."""
    first = min(side)
    aid = f"bench-{trial}-{first}"
    ids = [w.id for w in spec.waypoints]
    assignments = tuple(AssignmentFact(w, first, aid, 2 + trial, first, 0, i)
                        for i, w in enumerate(ids))
    record = AuctionRecord(aid, 2 + trial, first, "peer lost", tuple(sorted(side)), "d", 0.0)
    captures = tuple(InspectionFact(ids[(i * 7 + int(first)) % len(ids)], first,
                                    f"c{trial}-{first}-{i}", float(i))
                     for i in range(FACTS_PER_SIDE))
    return Facts(spec.mission_id, assignments=assignments, inspections=captures,
                 auctions=(record,))


async def merge_on_reconnect(work: Path) -> dict[str, list[float]]:
    ports = {d: free_loopback_port() for d in DRONES}
    switch = PartitionSwitch(ports)
    dial = switch.connect_map()
    zenoh_config = work / "zenoh.json5"
    zenoh_config.write_text(json.dumps({"scouting": {"multicast": {"enabled": False},
                                                     "gossip": {"enabled": False}}}))
    secret = secrets.token_bytes(32)
    nodes = {d: SwarmLinkNode(SwarmLinkConfig(
        drone_id=d, fleet_id="bench", fleet_secret=secret,
        listen=(f"tcp/127.0.0.1:{ports[d]}",), connect=tuple(dial[d]),
        zenoh_config=zenoh_config, lease_ms=1000)) for d in DRONES}
    kbs = {d: KnowledgeBase(work / f"kb-{d}.sqlite") for d in DRONES}
    syncs = {d: MissionSync(nodes[d].client(), kbs[d]) for d in DRONES}
    spec = MissionSpec.create("bench", "merge", time.time(), 20.0,
                              tuple(pv_plant_layout(60, seed=3)))
    times: dict[str, list[float]] = {"rejoined": [], "merged": []}

    def everyone_sees_everyone() -> bool:
        return all(nodes[d].peers == set(DRONES) - {d} for d in DRONES)

    def one_digest() -> bool:
        return len({kb.state.digest() for kb in kbs.values()}) == 1

    await switch.start()
    try:
        for d in DRONES:
            await nodes[d].start()
            await syncs[d].start()
        await _until(everyone_sees_everyone, 30, "full view")
        await syncs["1"].publish(Facts(spec.mission_id, spec=spec))
        await _until(one_digest, 30, "one digest")
        for trial in range(TRIALS):
            switch.split(SIDES)
            await _until(lambda: all(nodes[d].peers == g - {d} for g in SIDES for d in g), 30,
                         "split")
            for side in SIDES:
                await syncs[min(side)].publish(_side_facts(spec, side, trial))
            await _until(lambda: all(len({kbs[d].state.digest() for d in g}) == 1
                                     for g in SIDES), 30, "one digest per side")
            restored = time.monotonic()
            switch.heal()
            await _until(everyone_sees_everyone, 60, "full view after the heal")
            times["rejoined"].append(time.monotonic() - restored)
            await _until(one_digest, 60, "one digest after the heal")
            times["merged"].append(time.monotonic() - restored)
    finally:
        for d in DRONES:
            await syncs[d].stop()
            await nodes[d].stop()
            kbs[d].close()
        await switch.stop()
    return times


def run_sim(out: Path, *args: str) -> dict[str, Any]:
    done = subprocess.run(
        [sys.executable, "-m", "pvswarm", "--log-format", "json", "sim", "--json",
         "--out", str(out), *SIM, *args],
        capture_output=True, timeout=600, check=False,
    )
    if not done.stdout.strip():
        raise RuntimeError(f"pvswarm sim {' '.join(args)}: {done.stderr.decode()[-2000:]}")
    summary: dict[str, Any] = json.loads(done.stdout)
    return summary


def missions(work: Path) -> None:
    cases: list[tuple[str, list[str]]] = [
        ("no partition (baseline)", []),
        ("conservative, grace 60 s", ["--partition", SPLIT, "--partition-policy", "conservative"]),
        ("optimistic", ["--partition", SPLIT, "--partition-policy", "optimistic"]),
        ("conservative, grace 20 s", ["--partition", SPLIT, "--partition-policy", "conservative",
                                      "--partition-grace", "20"]),
        ("no partition (again)", []),
    ]
    print(f"\n2. missions: {' '.join(SIM)}, partition {SPLIT} (simulated s)")
    print(f"   {'case':26} {'inspected':>9} {'dup':>4} {'confl':>5} {'mission s':>9} "
          f"{'vs base':>7} {'distance m':>10} {'extra m':>8} {'ratio':>6} {'merged s':>8} "
          f"{'auctions':>8}")
    runs = [(name, run_sim(work / f"sim-{i}", *args)) for i, (name, args) in enumerate(cases)]
    base = runs[0][1]
    base_time = statistics.mean([runs[0][1]["mission_time_s"], runs[-1][1]["mission_time_s"]])
    for name, s in runs:
        merges = s.get("partition_merges") or [{}]
        merged = merges[0].get("merged_after_s")
        extra = s["total_distance_m"] - base["total_distance_m"]
        print(f"   {name:26} {s['waypoints_inspected']:>4}/{s['waypoints_total']:<4} "
              f"{s['waypoints_duplicated']:>4} {s.get('merge_conflicts', 0):>5} "
              f"{s['mission_time_s']:>9.1f} {s['mission_time_s'] / base_time:>6.2f}x "
              f"{s['total_distance_m']:>10.1f} {extra:>+8.1f} "
              f"{s['total_distance_m'] / max(base['total_distance_m'], 1e-9):>5.2f}x "
              f"{'-' if merged is None else f'{merged:.1f}':>8} {s['auctions']:>8}",
              flush=True)
        if not s["knowledge_bases_equal"] or not s["completed"]:
            print(f"   ^ completed={s['completed']} knowledge_bases_equal="
                  f"{s['knowledge_bases_equal']}")
    print(f"   allocation: plugin {DEFAULT_PLUGIN!r}; each run's summary.json is under {work}")


def real_links(work: Path) -> None:
    from tests.partition.netns import LabUnavailable, NetnsLab, check_lab_possible
    from tests.partition.test_netns_partition import agreed, sees, start_fleet

    try:
        check_lab_possible()
    except LabUnavailable as exc:
        print(f"\n3. real links: skipped ({exc})")
        return
    sides = [{"1", "2", "3"}, {"4", "5"}]
    everyone = sides[0] | sides[1]
    print("\n3. real links: network namespaces, 5 hosts, bridges joined by a link taken down")
    for gossip, trials in ((False, 2), (True, 2)):
        cut: list[tuple[float, float]] = []
        back: list[tuple[float, float]] = []
        folder = work / f"lab-{'gossip' if gossip else 'plain'}"
        folder.mkdir()
        with NetnsLab({"A": ["1", "2", "3"], "B": ["4", "5"]}, folder, gossip=gossip) as lab:
            start_fleet(lab, "optimistic", waypoints=20)
            for _ in range(trials):
                lab.set_trunk("A", "B", up=False)
                start = time.monotonic()
                seen: dict[str, float] = {}
                while len(seen) < len(everyone) and time.monotonic() - start < 60:
                    for drone, host in lab.hosts.items():
                        side = next(g for g in sides if drone in g)
                        if drone not in seen and set(host.latest()["peers"]) == side - {drone}:
                            seen[drone] = time.monotonic() - start
                    time.sleep(0.01)
                if len(seen) < len(everyone):
                    raise TimeoutError(f"hosts {sorted(everyone - set(seen))} never saw the cut")
                cut.append((min(seen.values()), max(seen.values())))
                time.sleep(1.0)
                lab.set_trunk("A", "B", up=True)
                rejoined = lab.wait(lambda s: sees(s, [everyone]), 60, "everyone again")
                merged = rejoined + lab.wait(agreed, 60, "one digest")
                back.append((rejoined, merged))
                time.sleep(1.0)
        print(f"   gossip {'on ' if gossip else 'off'}, {trials} cuts: loss seen after "
              f"{' / '.join(f'{a:.1f}-{b:.1f} s' for a, b in cut)} (fastest-slowest host); "
              f"restore -> every peer {' / '.join(f'{a:.1f}' for a, _ in back)} s, "
              f"-> one digest {' / '.join(f'{b:.1f}' for _, b in back)} s", flush=True)


def main() -> None:
    import logging

    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.ERROR))
    started = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="pvswarm-bench-partition-"))
    times = asyncio.run(merge_on_reconnect(work))
    print(f"1. merge on reconnect, 5 Zenoh nodes, split 3|2, {TRIALS} trials, "
          f"{FACTS_PER_SIDE} captures + a {60}-waypoint auction per side")
    for key, label in (("rejoined", "link restored -> every peer seen again"),
                       ("merged", "link restored -> one digest everywhere")):
        values = times[key]
        print(f"   {label:40} median {statistics.median(values):6.2f} s   "
              f"max {max(values):6.2f} s")
    missions(work)
    real_links(work)
    print(f"\nbench_partition total {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
