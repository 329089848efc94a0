"""`pvswarm sim` with battery swaps end to end: a plan of two batteries per drone for two
drones with one crew, flown by stub autopilots sized for 300 s and real agents. Each drone
lands for a swap, the crew swaps it through the stub's control socket, the agent sees the
fresh battery and flies on; a battery that drops mid-sortie sends its drone home early and
back from that swap the remaining work is re-auctioned. (Whether a drone queues for the
crew depends on when the two land; the queue itself is tested in `test_crews.py`.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from survey.camera import PRESETS
from survey.files import write_plan
from tests.agent.plans import small_plan
from tests.fleetsim.test_coverage_sim import run_sim
from tests.support import ProcessGroup

pytestmark = pytest.mark.slow

RESERVE_PCT = 25.0


def test_drones_fly_sorties_swap_batteries_in_turn_and_finish_the_plant(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    plan = small_plan(rows=8, tables=2, length_m=25.0, camera=PRESETS["thermal-640"],
                      axis_deg=7.0)
    path = tmp_path / "plan.geojson"
    write_plan(path, plan)
    summary = run_sim(procs, tmp_path / "out", "--drones", "2", "--plan", str(path),
                      "--endurance", "300", "--swap-time", "60", "--crews", "1",
                      "--battery", "2@0.3:60", "--speedup", "10")
    assert summary["outcome"] == "complete"
    assert summary["coverage_fraction"] >= 0.999
    assert summary["waypoints_inspected"] == len(plan.passes)
    assert summary["faults_not_applied"] == []
    assert all(n >= 2 for n in summary["sorties"].values()), summary["sorties"]
    assert summary["swaps"] >= 2
    assert summary["swaps_refused"] == []
    assert len(summary["swap_waits_s"]) == summary["swaps"]
    assert summary["sortie_landing_pct_min"]["1"] >= RESERVE_PCT
    assert summary["mission_time_predicted_s"] > 0
    assert summary["auctions"] >= 2  # back early from the dropped battery's swap: rebalanced
    assert summary["knowledge_bases_equal"]
