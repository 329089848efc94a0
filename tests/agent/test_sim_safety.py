"""`pvswarm sim` with a QGroundControl plan as a field crew brings it, written by hand after
QGC's plan format: a Survey over the block, a fence and a rally point. The items the fleet
cannot fly are named before anything is sent; the survey is flown as passes; the fence and
rally point are on every stub vehicle before it arms; a vehicle with a dangerous failsafe set
refuses to fly naming the parameter and the others do its work."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from tests.agent.test_sim_cli import run_sim
from tests.support import ProcessGroup

pytestmark = pytest.mark.slow

HOME = (37.4419, -5.9876, 35.0)  # lat, lon, metres AMSL


def at(east: float, north: float) -> list[float]:
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0, HOME[0], HOME[1], 0)
    return [round(float(lat), 7), round(float(lon), 7)]


def waypoint(jump: int, east: float, north: float, alt: float | None, frame: int = 3
             ) -> dict[str, Any]:
    return {"type": "SimpleItem", "command": 16, "doJumpId": jump, "frame": frame,
            "autoContinue": True, "params": [0, 0, 0, None, *at(east, north), alt]}


CAMERA = {"CameraName": "IR 640", "SensorWidth": 7.68, "SensorHeight": 6.144,
          "ImageWidth": 640, "ImageHeight": 512, "FocalLength": 13, "Landscape": True,
          "DistanceMode": 2, "DistanceToSurface": HOME[2] + 30, "AdjustedFootprintSide": 8,
          "AdjustedFootprintFrontal": 4, "FrontalOverlap": 72, "SideOverlap": 55,
          "version": 2}
"""A 640 x 512 camera at 30 m above home (given AMSL): 2.8 cm/px, 17.7 x 14.2 m frames."""
BLOCK = [(20, 20), (60, 20), (60, 44), (20, 44)]
"""The surveyed block, east/north metres from home."""


def fenced_plan(path: Path) -> Path:
    corners = [at(-60, -60), at(160, -60), at(160, 160), at(-60, 160)]
    survey = {"type": "ComplexItem", "complexItemType": "survey", "version": 5, "angle": 90,
              "entryLocation": 0, "flyAlternateTransects": False,
              "polygon": [at(e, n) for e, n in BLOCK],
              "TransectStyleComplexItem": {"CameraCalc": CAMERA, "Items": [],
                                           "TurnAroundDistance": 10, "version": 2}}
    items = [
        {"type": "SimpleItem", "command": 22, "doJumpId": 1, "frame": 3,
         "params": [0, 0, 0, None, *at(0, 0), 20]},
        {"type": "SimpleItem", "command": 178, "doJumpId": 2, "frame": 2,
         "params": [1, 4, -1, 0, 0, 0, 0]},
        waypoint(3, 40, 90, None, frame=0),  # terrain mode: refused
        survey,
        {"type": "SimpleItem", "command": 21, "doJumpId": 30, "frame": 3,
         "params": [0, 0, 0, None, *at(0, 0), 0]},
    ]
    path.write_text(json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "hoverSpeed": 5,
                    "cruiseSpeed": 15, "plannedHomePosition": list(HOME), "items": items},
        "geoFence": {"version": 2, "circles": [], "polygons": [
            {"inclusion": True, "version": 1, "polygon": corners}]},
        "rallyPoints": {"version": 2, "points": [[*at(-20, 0), 20]]},
    }))
    return path


def test_a_fenced_qgc_plan_with_one_drone_whose_failsafes_fight_the_agent(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    plan = fenced_plan(tmp_path / "site.plan")
    refused = procs.start([sys.executable, "-m", "pvswarm", "sim", "--drones", "2",
                           "--plan", str(plan), "--out", str(tmp_path / "refused")])
    _, stderr = refused.communicate(timeout=60)
    assert refused.returncode == 2
    assert "mission item 2 (wp3): refused: no altitude" in stderr.decode()
    assert not (tmp_path / "refused" / "fleet").exists()

    px4_defaults = tmp_path / "px4-defaults.params"
    px4_defaults.write_text("NAV_DLL_ACT=0\n")
    out = tmp_path / "run"
    summary = run_sim(procs, out, "--drones", "2", "--plan", str(plan), "--skip-refused",
                      "--vehicle-params", f"2={px4_defaults}", "--speedup", "20")
    assert summary["outcome"] == "complete"
    passes = summary["passes_total"]
    assert passes >= 3 and summary["waypoints_inspected"] == passes
    assert summary["coverage_fraction"] >= 0.999
    assert summary["per_drone"]["2"]["state"].startswith("retired: pre-flight: NAV_DLL_ACT = 0")
    assert summary["per_drone"]["1"]["inspected"] == passes
    for drone in ("1", "2"):
        events = [json.loads(line) for line in
                  (out / "fleet" / f"drone-{drone}" / "stub.log").read_text().splitlines()]
        stored = {e["mission_type"]: e["items"] for e in events if e["event"] == "plan_stored"}
        assert stored == {1: 4, 2: 1}, drone  # fence: 4 vertices; rally: 1 point
        armed = [k for k, e in enumerate(events) if e.get("text") == "Armed by external command"]
        assert len(armed) == (1 if drone == "1" else 0), drone
        if armed:
            assert max(k for k, e in enumerate(events) if e["event"] == "plan_stored") < armed[0]
