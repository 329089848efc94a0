"""`pvswarm auction run` in-process: JSON keys, the picture, and clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pvswarm.main import main


def test_json_has_the_promised_keys_and_every_waypoint_once(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "map.png"
    assert main(["auction", "run", "--random", "24", "--drones", "4", "--seed", "2",
                 "--plot", str(png), "--json", "--kill", "d2@1"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("plugin", "drones", "waypoints", "routes", "total_distance_m", "makespan_m",
                "messages", "rounds", "converged", "wall_s"):
        assert key in out, key
    assert out["converged"] and out["drones"] == 4 and out["waypoints"] == 24
    assigned = [w for r in out["routes"].values() for w in r]
    assert len(assigned) == len(set(assigned)) == 24 and "d2" not in out["routes"]
    assert out["makespan_m"] == max(out["distance_m"].values())
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_table_without_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["auction", "run", "--random", "6", "--drones", "2"]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "d1" in out


def test_plan_file_with_a_launch_point(capsys: pytest.CaptureFixture[str],
                                       tmp_path: Path) -> None:
    plan = tmp_path / "rows.csv"
    plan.write_text("id,lat,lon\na,47.0001,8.0001\nb,47.0002,8.0002\nc,47.0003,8.0001\n")
    assert main(["auction", "run", "--plan", str(plan), "--drones", "2",
                 "--launch", "47.0,8.0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["waypoints"] == 3


def test_a_qgc_plan_is_allocated_from_its_home_and_nothing_is_silently_unassigned(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    def waypoint(jump: int, lat: float, lon: float, alt: float, frame: int = 3) -> object:
        return {"type": "SimpleItem", "command": 16, "doJumpId": jump, "frame": frame,
                "params": [0, 0, 0, None, lat, lon, alt]}

    doc = {"fileType": "Plan", "version": 1, "mission": {
        "plannedHomePosition": [47.397, 8.5455, 488.0],
        "items": [waypoint(1, 47.4104, 8.5654, 60), waypoint(2, 47.397, 8.5853, 638.0, 0),
                  waypoint(3, 47.70, 8.5455, 40)]}}
    plan = tmp_path / "site.plan"
    plan.write_text(json.dumps(doc))
    assert main(["auction", "run", "--plan", str(plan), "--drones", "2"]) == 2
    assert "mission item 1 (wp2): refused: 638 m AMSL is 150.0 m above home" in (
        capsys.readouterr().err)
    assert main(["auction", "run", "--plan", str(plan), "--drones", "2", "--skip-refused",
                 "--json"]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["unassigned"] == ["wp3"]
    assert ("unassigned wp3: no drone can reach it and return with the battery reserve "
            "(from 47.397000, 8.545500)") in captured.err


@pytest.mark.parametrize(("args", "message"), [
    (["--plan", "missing.geojson", "--drones", "2"], "missing.geojson: cannot read"),
    (["--random", "5", "--drones", "0"], "--drones must be in 1..256"),
    (["--random", "5", "--drones", "2", "--plugin", "nope"], "unknown plugin 'nope'"),
    (["--random", "5", "--drones", "2", "--launch", "north"], "expected LAT,LON"),
    (["--random", "5", "--drones", "2", "--kill", "d9@3"], "ID one of d1..d2"),
])
def test_bad_input_is_a_clear_error(capsys: pytest.CaptureFixture[str], args: list[str],
                                    message: str) -> None:
    assert main(["auction", "run", *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("kill", ["d1@start", "d1@digest", "d2@agreed", "d3@0"])
def test_kills_at_every_moment_still_assign_every_waypoint_once(
        capsys: pytest.CaptureFixture[str], kill: str) -> None:
    assert main(["auction", "run", "--random", "20", "--drones", "3", "--seed", "5",
                 "--starters", "d1", "--kill", kill, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assigned = [w for r in out["routes"].values() for w in r]
    assert out["converged"] and sorted(assigned) == sorted(set(assigned)) and len(assigned) == 20
    victim = kill.partition("@")[0]
    assert out["killed"] == [victim] and victim not in out["routes"]


@pytest.mark.parametrize(("args", "plugin"), [
    ([], "minmax"),
    (["--objective", "makespan"], "minmax"),
    (["--objective", "total-distance"], "sga"),
    (["--objective", "makespan", "--plugin", "sga"], "sga"),
])
def test_the_objective_chooses_the_plugin(capsys: pytest.CaptureFixture[str], args: list[str],
                                          plugin: str) -> None:
    assert main(["auction", "run", "--random", "20", "--drones", "3", "--json", *args]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plugin"] == plugin and out["converged"]


def test_spread_drones_start_over_the_plant(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["auction", "run", "--random", "40", "--drones", "4", "--spread", "--json"]) == 0
    spread = json.loads(capsys.readouterr().out)
    assert main(["auction", "run", "--random", "40", "--drones", "4", "--json"]) == 0
    common = json.loads(capsys.readouterr().out)
    assert spread["converged"] and spread["makespan_m"] < common["makespan_m"]
    assert all(spread["routes"].values())


def test_an_unknown_objective_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["auction", "run", "--random", "5", "--drones", "2", "--objective", "fastest"])
    assert exc.value.code == 2
    assert "invalid choice: 'fastest'" in capsys.readouterr().err


def test_drones_start_at_their_launch_sites_and_take_the_work_beside_them(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plan = tmp_path / "rows.csv"
    plan.write_text("id,lat,lon\nw1,47.0001,8.0001\nw2,47.0003,8.0001\n"
                    "e1,47.0001,8.0031\ne2,47.0003,8.0031\n")
    assert main(["auction", "run", "--plan", str(plan), "--drones", "2", "--json",
                 "--launch", "47.0,8.0", "--launch", "47.0,8.0032"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [(s["name"], s["drones"]) for s in out["launch_sites"]] == [
        ("launch-1", ["d1"]), ("launch-2", ["d2"])]
    assert sorted(out["routes"]["d1"]) == ["w1", "w2"]
    assert sorted(out["routes"]["d2"]) == ["e1", "e2"]


@pytest.mark.parametrize(("launch", "message"), [
    (["47.0,8.0", "47.0,9.0"], "km from the nearest work of the plan"),
    (["47.0,8.0", "47.0;8.0"], "--launch '47.0;8.0': expected LAT,LON"),
])
def test_a_bad_launch_site_is_refused_before_any_auction(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, launch: list[str],
        message: str) -> None:
    plan = tmp_path / "rows.csv"
    plan.write_text("id,lat,lon\na,47.0001,8.0001\nb,47.0002,8.0002\n")
    args = [a for x in launch for a in ("--launch", x)]
    assert main(["auction", "run", "--plan", str(plan), "--drones", "2", *args]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.out == ""
