"""`pvswarm sim` end to end: stub autopilots and agents as real processes on loopback."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pymap3d
import pytest

from agent.testing import distance_m
from agent.track import read_flights
from fleetsim.pads import PAD_SPACING_M
from fleetsim.runner import launch_point
from ground.pv_layout import pv_plant_layout
from tests.exiftool import read_tags
from tests.support import ProcessGroup, run_sim

pytestmark = pytest.mark.slow

SITES_APART_M = 150.0
LANDED_ON_PAD_M = 3.0
NEAR_OWN_SITE_M = PAD_SPACING_M + LANDED_ON_PAD_M  # a site's second drone stands 5 m east


def test_three_drones_from_two_launch_sites_inspect_twelve_waypoints(
        procs: ProcessGroup, tmp_path: Path) -> None:
    west = launch_point(tuple(pv_plant_layout(12)))
    lat, lon, _ = pymap3d.enu2geodetic(SITES_APART_M, 0.0, 0.0, *west, 0.0)
    east = (float(lat), float(lon))
    summary = run_sim(procs, tmp_path, "--drones", "3", "--waypoints", "12", "--speedup", "20",
                      "--launch", f"{west[0]},{west[1]}", "--launch", f"{east[0]},{east[1]}")
    assert [(s["name"], s["drones"]) for s in summary["launch_sites"]] == [
        ("launch-1", ["1", "2"]), ("launch-2", ["3"])]
    for drone, own, other in (("1", west, east), ("2", west, east), ("3", east, west)):
        flights = read_flights(tmp_path / "fleet" / f"drone-{drone}" / "track.csv")
        assert flights and all(down is not None for _, down in flights), drone
        for up, down in flights:  # from its pad at its own site, back to it
            assert down is not None
            assert distance_m(up, own) <= NEAR_OWN_SITE_M and distance_m(down, own) <= (
                NEAR_OWN_SITE_M), (drone, up, down)
            assert distance_m(down, other) > SITES_APART_M / 2
        keys = summary["per_drone"][drone]
        assert keys["landings"] == len(flights)
        assert keys["landing_offset_m_max"] <= LANDED_ON_PAD_M, keys
        assert keys["takeoff_offset_m_max"] <= LANDED_ON_PAD_M, keys
    assert summary["completed"]
    assert summary["waypoints_total"] == 12
    assert summary["waypoints_inspected"] == 12
    assert summary["waypoints_duplicated"] == 0
    assert summary["knowledge_bases_equal"]
    assert sum(d["inspected"] for d in summary["per_drone"].values()) == 12
    assert {d["state"] for d in summary["per_drone"].values()} == {"done"}  # all landed
    assert Path(summary["map"]).stat().st_size > 10_000
    captures = list(Path(summary["captures"]).rglob("*.json"))
    assert len(captures) >= 12
    meta = json.loads(captures[0].read_text())
    assert {"waypoint_id", "lat", "lon", "ok", "scores"} <= set(meta)
    report = json.loads(Path(summary["report"]).read_text())
    assert report["captures"] == len(captures) and report["problems"] == []
    frames = [c.with_name(json.loads(c.read_text())["file"]) for c in captures]
    tags = read_tags(frames)
    for sidecar, frame in zip(captures, frames, strict=True):
        position = json.loads(sidecar.read_text())
        t = tags[frame.name]
        e, n, _ = pymap3d.geodetic2enu(t["Composite:GPSLatitude"], t["Composite:GPSLongitude"],
                                       0.0, position["lat"], position["lon"], 0.0)
        assert (e * e + n * n) ** 0.5 < 1.0, frame.name  # within a metre of the sidecar


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--drones", "3", "--waypoints", "5", "--kill", "7@0.5"], "no drone '7'"),
        (["--drones", "3", "--waypoints", "5", "--kill", "2@1.5"], "within 0..1"),
        (["--drones", "3", "--waypoints", "5", "--battery", "2@0.5"], "ID@F:PCT"),
        (["--drones", "3", "--waypoints", "5", "--partition", "1,2@0.5"], "two non-empty"),
        (["--drones", "0", "--waypoints", "5"], "at least 1"),
        (["--drones", "2", "--waypoints", "5", "--launch", "37.4"], "expected LAT,LON"),
        (["--drones", "2", "--waypoints", "5", "--launch", "47.0,8.0"],
         "km from the nearest work"),
    ],
)
def test_bad_fault_plans_are_refused_before_anything_starts(
    procs: ProcessGroup, tmp_path: Path, args: list[str], message: str
) -> None:
    proc = procs.start([sys.executable, "-m", "pvswarm", "sim", "--out",
                        str(tmp_path), *args])
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert message in stderr.decode()
    assert not (tmp_path / "fleet").exists()


def test_a_bad_plan_file_names_the_feature(procs: ProcessGroup, tmp_path: Path) -> None:
    plan = tmp_path / "plan.geojson"
    plan.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-5.98, 37.44]}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-5.98, 137.44]}},
    ]}))
    proc = procs.start([sys.executable, "-m", "pvswarm", "sim", "--drones", "2",
                        "--plan", str(plan), "--out", str(tmp_path / "out")])
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "feature 1: lat 137.44 outside" in stderr.decode()


def test_a_launch_site_pinning_a_drone_the_fleet_lacks_is_refused(
        procs: ProcessGroup, tmp_path: Path) -> None:
    plan = tmp_path / "plan.geojson"
    plan.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-5.98, 37.44]}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-5.9802, 37.4398]},
         "properties": {"role": "launch", "name": "gate", "drones": ["7"]}},
    ]}))
    proc = procs.start([sys.executable, "-m", "pvswarm", "sim", "--drones", "2",
                        "--plan", str(plan), "--out", str(tmp_path / "out")])
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert ("launch site gate pins drone '7', which is not one of the fleet's (1, 2); "
            "nothing was flown") in stderr.decode()
    assert not (tmp_path / "out" / "fleet").exists()


def cluster_plan(tmp_path: Path) -> Path:
    """Three clusters of four rows, far apart: every drone of three gets one cluster."""
    rows = []
    for name, (east, north) in {"A": (100, 0), "B": (0, 100), "C": (85, 85)}.items():
        for k in range(4):
            lat, lon, _ = pymap3d.enu2geodetic(east, north + 7 * k, 0, 37.4419, -5.9876, 0)
            rows.append(f"{name}{k + 1},{lat:.7f},{lon:.7f}")
    path = tmp_path / "clusters.csv"
    path.write_text("id,lat,lon\n" + "\n".join(rows) + "\n")
    return path


def small(tmp_path: Path, speedup: float = 20) -> list[str]:
    return ["--drones", "3", "--plan", str(cluster_plan(tmp_path)), "--speedup", f"{speedup:g}"]


def test_blurred_captures_are_reassigned_until_the_camera_is_judged_bad(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    summary = run_sim(procs, tmp_path, *small(tmp_path), "--blur", "2@0")
    assert summary["completed"]
    assert summary["captures_rejected"] >= 1
    assert summary["waypoints_inspected"] == 12
    assert summary["waypoints_failed"] == 0
    assert summary["auctions"] >= 2
    captures = [json.loads(p.read_text()) for p in Path(summary["captures"]).rglob("*.json")]
    rejected = {c["waypoint_id"] for c in captures if not c["ok"]}
    assert rejected and all(c["drone_id"] == "2" for c in captures if not c["ok"])
    accepted_by = {c["waypoint_id"]: c["drone_id"] for c in captures if c["ok"]}
    assert all(accepted_by[w] != "2" for w in rejected)  # another drone re-flew each one
    assert summary["per_drone"]["2"]["state"].startswith("retired: bad camera")


def test_low_battery_hands_off_and_returns(procs: ProcessGroup, tmp_path: Path) -> None:
    # No spare batteries (`--swap-time 0`): the drone cannot finish, so it hands its rows off.
    # A slower clock: the drop must land while drone 2 still has most of its cluster to fly,
    # however far ahead of the others a loaded machine lets it run (a tenth of the rows).
    summary = run_sim(procs, tmp_path, *small(tmp_path, speedup=10), "--battery", "2@0.1:30",
                      "--swap-time", "0")
    assert summary["completed"]  # completed includes: every living drone back on the ground
    assert summary["waypoints_inspected"] == 12
    assert summary["waypoints_duplicated"] == 0
    assert summary["per_drone"]["2"]["state"].startswith("retired: low battery")


def test_an_agent_killed_and_restarted_resumes_from_its_knowledge_base(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    # The grace (30 s wall here) must outlast the restart, however loaded the machine is; at
    # a fifth of the mission done drone 2 has rows of its cluster left to resume.
    summary = run_sim(procs, tmp_path, *small(tmp_path), "--restart", "2@0.2",
                      "--partition-grace", "600")
    assert summary["completed"]
    assert summary["waypoints_inspected"] == 12
    assert summary["waypoints_duplicated"] == 0
    events = [json.loads(line) for line in
              (tmp_path / "fleet" / "drone-2" / "agent.log").read_text().splitlines()
              if line.startswith("{")]
    ready = [i for i, e in enumerate(events) if e.get("event") == "agent_ready"]
    assert len(ready) == 2
    after_restart = events[ready[1]:]
    loaded = [e for e in events[:ready[1]] if e.get("event") == "kb_loaded"]
    assert loaded and loaded[-1]["mission_id"]  # the restart began from the stored mission
    assert any(e.get("event") == "capture_scored" for e in after_restart)
    assert ready[1] > 0 and events[ready[1]].get("incarnation") == 1


def test_a_killed_drone_s_work_is_finished_and_a_fault_aimed_at_it_later_is_skipped(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    # Both fall due at the same poll; the kill comes first in the plan. At a quarter of the
    # mission drone 2 still has rows of its cluster for the survivors to take over.
    summary = run_sim(procs, tmp_path, *small(tmp_path), "--kill", "2@0.25",
                      "--battery", "2@0.25:26")
    assert summary["faults_not_applied"] == []
    assert summary["faults_skipped"] == [{"fault": "battery 2@0.25:26",
                                          "why": "drone 2 is already dead"}]
    assert summary["outcome"] == "complete"
    assert summary["completed"]
    assert summary["waypoints_inspected"] == 12
    assert summary["waypoints_duplicated"] == 0
    assert summary["per_drone"]["2"]["state"] == "killed"
    assert {d["state"] for k, d in summary["per_drone"].items() if k != "2"} == {"done"}
    assert summary["detection_latency_s"]["2"] < 2.0
    assert "2" in summary["recovery_latency_s"]
    assert summary["knowledge_bases_equal"]


def test_work_no_live_drone_can_take_is_reported_stranded_at_once(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    # Two bad cameras retire 2 and 3; then 1, the last able drone, is killed.
    summary = run_sim(procs, tmp_path, *small(tmp_path), "--blur", "3@0", "--glare", "2@0",
                      "--kill", "1@0.5", "--timeout", "200")
    assert summary["outcome"] == "stranded"
    stranded = summary["stranded"]
    assert stranded and summary["waypoints_stranded"] == len(stranded)
    assert (summary["waypoints_inspected"] + summary["waypoints_failed"] + len(stranded)
            == summary["waypoints_total"] == 12)
    why = set(stranded.values())
    assert len(why) == 1 and "1 lost" in why.pop()
    assert "joining" in summary["unblock"]
    for drone in ("2", "3"):
        state = summary["per_drone"][drone]["state"]
        assert state.startswith("retired: bad camera") and "stranded" in state
    assert summary["wall_time_s"] < 100  # ended by itself, not at the timeout
