"""`pvswarm sim --partition` end to end: five real agents and stub autopilots, the drone-to-drone
links cut mid-mission by the launcher's relays, under each policy, healed or not."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests import support
from tests.support import ProcessGroup

pytestmark = pytest.mark.slow

FLEET = ["--drones", "5", "--waypoints", "30", "--speedup", "20"]


def run_sim(procs: ProcessGroup, out: Path, *args: str) -> dict[str, Any]:
    summary = support.run_sim(procs, out, *FLEET, *args)
    assert summary["partitions"] == 1 and summary["faults_not_applied"] == []
    assert summary["completed"]
    assert summary["waypoints_inspected"] == 30 and summary["waypoints_failed"] == 0
    return summary


def digests(summary: dict[str, Any], drones: str) -> set[str]:
    return {summary["per_drone"][d]["digest"] for d in drones.split(",")}


def test_a_split_healed_within_the_grace_duplicates_nothing(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    # 40 simulated s apart (2 s of wall time), well inside the 200 s grace even counting
    # the lease and Zenoh's reconnection, which run on wall time
    summary = run_sim(procs, tmp_path, "--partition", "1,2,3|4,5@0.3:40",
                      "--partition-policy", "conservative", "--partition-grace", "200")
    assert summary["knowledge_bases_equal"]
    assert summary["waypoints_duplicated"] == 0
    assert summary["merge_conflicts"] == 0
    merge = summary["partition_merges"][0]
    assert merge["healed_mission_s"] is not None and merge["merged_after_s"] is not None


def test_optimistic_sides_duplicate_at_most_what_they_both_claimed(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    summary = run_sim(procs, tmp_path, "--partition", "1,2,3|4,5@0.3:60",
                      "--partition-policy", "optimistic")
    assert summary["knowledge_bases_equal"]
    merge = summary["partition_merges"][0]
    left_at_split = summary["waypoints_total"] - merge["done_at_split"]
    assert 1 <= summary["merge_conflicts"] <= left_at_split
    assert summary["waypoints_duplicated"] <= summary["merge_conflicts"]


def test_a_permanent_split_leaves_no_hole(procs: ProcessGroup, tmp_path: Path) -> None:
    summary = run_sim(procs, tmp_path, "--partition", "1,2,3|4,5@0.3",
                      "--partition-policy", "conservative", "--partition-grace", "30")
    merge = summary["partition_merges"][0]
    assert merge["healed_mission_s"] is None
    assert all(n > 0 for n in merge["inspected_during"].values()), merge
    # each side agrees within itself; the sides never met, and the report says so
    assert len(digests(summary, "1,2,3")) == 1 and len(digests(summary, "4,5")) == 1
    assert not summary["knowledge_bases_equal"]
    assert summary["waypoints_duplicated"] <= summary["merge_conflicts"]


def test_a_drone_isolated_alone_keeps_working_and_merges_back(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    summary = run_sim(procs, tmp_path, "--partition", "1,2,3,4|5@0.3:60",
                      "--partition-policy", "optimistic")
    merge = summary["partition_merges"][0]
    assert merge["inspected_during"]["5"] >= 1
    assert merge["merged_after_s"] is not None
    assert summary["knowledge_bases_equal"]
    assert not summary["per_drone"]["5"]["state"].startswith("retired")
    assert summary["waypoints_duplicated"] <= summary["merge_conflicts"]
