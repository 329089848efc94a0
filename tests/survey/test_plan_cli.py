"""`pvswarm plan` and `pvswarm plant example` as an operator runs them: the generated ~2 ha
fixed-tilt and tracker plants with the thermal preset at 3 cm/px plan to full coverage at
the pinhole altitude and under the blur limit; a broken plant is refused naming the table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from pvswarm.main import main
from survey.camera import camera_preset
from survey.files import read_plan
from tests.survey.helpers import collection, feature, square

THERMAL = camera_preset("thermal-640")
PINHOLE_ALTITUDE_M = 0.03 * 13.0e-3 / 12.0e-6


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _plan_json(capsys: pytest.CaptureFixture[str], plant: Path, out: Path,
               *extra: str) -> dict[str, Any]:
    code, stdout, stderr = _run(capsys, "plan", str(plant), "--camera", "thermal-640",
                                "--gsd-cm", "3", "--out", str(out), "--json", *extra)
    assert code == 0, stderr
    summary: dict[str, Any] = json.loads(stdout)
    return summary


@pytest.mark.parametrize("kind", ["fixed-tilt", "tracker"])
def test_a_generated_plant_plans_to_full_coverage_at_the_pinhole_altitude_under_the_blur_limit(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str) -> None:
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    code, stdout, _ = _run(capsys, "plant", "example", kind, "--out", str(plant))
    assert code == 0
    assert json.loads(stdout)["tables"] > 50
    summary = _plan_json(capsys, plant, out)
    assert summary["planned_coverage"] == 1.0
    assert summary["altitude_m"] == pytest.approx(PINHOLE_ALTITUDE_M, abs=1e-3)
    assert summary["gsd_cm"] == 3.0
    assert summary["footprint_m"] == [15.36, 19.2]
    assert summary["speed_m_s"] <= THERMAL.max_speed_m_s(PINHOLE_ALTITUDE_M)
    assert summary["speed_m_s"] <= summary["blur_limit_m_s"]
    plan = read_plan(out)
    assert summary["passes"] == len(plan.passes) > 10
    assert summary["captures_planned"] == sum(p.captures for p in plan.passes)
    assert summary["pass_length_m"] == pytest.approx(sum(p.length_m for p in plan.passes),
                                                     abs=0.1)


def test_max_speed_and_overlaps_reach_the_plan(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    _run(capsys, "plant", "example", "fixed-tilt", "--out", str(plant))
    summary = _plan_json(capsys, plant, out, "--max-speed", "1.5", "--front-overlap", "0.7",
                         "--side-overlap", "0.5")
    assert (summary["speed_m_s"], summary["speed_limited_by"]) == (1.5, "max-speed")
    assert summary["capture_spacing_m"] == pytest.approx(15.36 * 0.3, abs=1e-3)
    assert summary["line_spacing_m"] == pytest.approx(19.2 * 0.5, abs=1e-3)
    assert summary["planned_coverage"] == 1.0
    across = _plan_json(capsys, plant, out, "--heading", "353")
    assert across["planned_coverage"] == 1.0
    assert {round(p.heading_deg) for p in read_plan(out).passes} == {173}


def test_a_broken_polygon_is_refused_by_its_id_and_nothing_is_written(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bowtie = [[[-5.9876, 37.4419], [-5.9875, 37.4420], [-5.9875, 37.4419],
               [-5.9876, 37.4420], [-5.9876, 37.4419]]]
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    plant.write_text(json.dumps(collection(feature("A-01", [square(-5.9876, 37.4430)]),
                                           feature("B-07", bowtie))))
    code, stdout, stderr = _run(capsys, "plan", str(plant), "--camera", "thermal-640",
                                "--gsd-cm", "3", "--out", str(out))
    assert code == 2
    assert stdout == ""
    assert stderr.count("\n") == 1
    assert "feature 1 (B-07): self-intersecting near lon -5.98755" in stderr
    assert not out.exists()


@pytest.mark.parametrize(("args", "reason"), [
    (["--camera", "flir"], "'flir' is not a preset"),
    (["--gsd-cm", "30"], "above the 120 m ceiling"),
    (["--gsd-cm", "3", "--ceiling", "30"], "above the 30 m ceiling"),
    (["--side-overlap", "1.5"], "side overlap 1.5 is outside"),
])
def test_bad_camera_or_arguments_exit_2_with_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str],
        reason: str) -> None:
    plant = tmp_path / "plant.geojson"
    plant.write_text(json.dumps(collection(feature("A", [square(-5.9876, 37.4419, 30)]))))
    argv = {"--camera": "thermal-640", "--gsd-cm": "3"}
    for key, value in zip(args[::2], args[1::2], strict=True):
        argv[key] = value
    flat = [x for kv in argv.items() for x in kv]
    code, _, stderr = _run(capsys, "plan", str(plant), *flat, "--out",
                           str(tmp_path / "plan.geojson"))
    assert code == 2
    assert stderr.startswith("pvswarm plan: error: ")
    assert reason in stderr
    assert stderr.count("\n") == 1


def test_a_gsd_that_is_not_a_number_is_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["plan", "p.geojson", "--camera", "thermal-640", "--gsd-cm", "fine", "--out",
              str(tmp_path / "x")])
    assert stop.value.code == 2


def test_a_kml_plant_plans_like_its_geojson(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    ring = square(-5.9876, 37.4419, 30)
    coords = " ".join(f"{lon},{lat}" for lon, lat in ring)
    (tmp_path / "p.kml").write_text(
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark><name>T1</name>'
        f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates>"
        "</LinearRing></outerBoundaryIs></Polygon></Placemark></Document></kml>")
    (tmp_path / "p.geojson").write_text(json.dumps(collection(feature("T1", [ring]))))
    from_kml = _plan_json(capsys, tmp_path / "p.kml", tmp_path / "a.geojson")
    from_geojson = _plan_json(capsys, tmp_path / "p.geojson", tmp_path / "b.geojson")
    assert {k: v for k, v in from_kml.items() if k != "plan"} == \
        {k: v for k, v in from_geojson.items() if k != "plan"}


def test_the_installed_command_plans_and_tells_the_operator(tmp_path: Path) -> None:
    pvswarm = Path(sys.executable).with_name("pvswarm")
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    subprocess.run([str(pvswarm), "plant", "example", "tracker", "--origin=-33.9,18.6",
                    "--out", str(plant)], check=True, capture_output=True, timeout=60)
    done = subprocess.run([str(pvswarm), "plan", str(plant), "--camera", "thermal-640",
                           "--gsd-cm", "3", "--out", str(out)],
                          check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "thermal-640 at 32.5 m for 3 cm/px" in done.stdout
    assert "planned coverage 100.0000%" in done.stdout
    assert read_plan(out).frame.origin[1] < -33.8


def test_with_drones_the_plan_reports_the_predicted_mission_sorties_and_swaps(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    assert _run(capsys, "plant", "example", "fixed-tilt", "--out", str(plant))[0] == 0
    two = _plan_json(capsys, plant, out, "--drones", "2", "--endurance", "300",
                     "--swap-time", "60", "--crews", "1")["fleet"]
    four = _plan_json(capsys, plant, out, "--drones", "4", "--endurance", "300",
                      "--swap-time", "60", "--crews", "1")["fleet"]
    assert set(two["sorties"]) == {"1", "2"}
    assert sum(two["sorties"].values()) == len(two["swaps"]) + 2  # a swap between sorties
    assert all(s["done_at_s"] == pytest.approx(s["starts_at_s"] + 60.0) for s in two["swaps"])
    assert two["unflyable"] == [] and two["unassigned"] == []
    assert 0 < four["mission_time_predicted_s"] < two["mission_time_predicted_s"]
    code, _, err = _run(capsys, "plan", str(plant), "--camera", "thermal-640", "--gsd-cm", "3",
                        "--out", str(out), "--drones", "0")
    assert code == 2 and "--drones" in err


def test_launch_sites_are_written_into_the_plan_and_each_drone_is_predicted_from_its_own(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    assert _run(capsys, "plant", "example", "fixed-tilt", "--out", str(plant))[0] == 0
    _plan_json(capsys, plant, out)
    plan = read_plan(out)
    east = max(float(p.end[0]) for p in plan.passes) + 20.0
    (west_lon, west_lat), (east_lon, east_lat) = plan.frame.to_lonlat([(-20.0, -20.0),
                                                                       (east, -20.0)])
    sites = ["--launch", f"{west_lat},{west_lon}", "--launch", f"{east_lat},{east_lon}"]
    fleet = _plan_json(capsys, plant, out, "--drones", "3", "--endurance", "300",
                       "--swap-time", "60", "--crews", "1", *sites)["fleet"]
    assert [(s["name"], s["drones"]) for s in fleet["launch_sites"]] == [
        ("launch-1", ["1", "2"]), ("launch-2", ["3"])]
    written = read_plan(out).launch_sites
    assert [(s.name, round(s.lat, 6), round(s.lon, 6)) for s in written] == [
        ("launch-1", round(west_lat, 6), round(west_lon, 6)),
        ("launch-2", round(east_lat, 6), round(east_lon, 6))]
    own = {"1": "launch-1", "2": "launch-1", "3": "launch-2"}
    assert fleet["swaps"] and all(s["site"] == own[s["drone"]] for s in fleet["swaps"])
    alone = [s for s in fleet["swaps"] if s["drone"] == "3"]
    assert alone and all(s["starts_at_s"] == s["landed_at_s"] for s in alone)  # its own crew
    code, text, _ = _run(capsys, "plan", str(plant), "--camera", "thermal-640", "--gsd-cm",
                         "3", "--out", str(out), "--drones", "3", "--endurance", "300", *sites)
    assert code == 0
    assert f"site launch-2 ({east_lat:.6f}, {east_lon:.6f}): drones 3" in text


@pytest.mark.parametrize(("launch", "why"), [
    (["north"], "--launch 'north': expected LAT,LON"),
    (["37.5,200"], "not a WGS84 latitude"),
    (["10,10"], "km from the nearest work of the plan"),
])
def test_a_bad_launch_site_exits_2_and_writes_nothing(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, launch: list[str],
        why: str) -> None:
    plant, out = tmp_path / "plant.geojson", tmp_path / "plan.geojson"
    assert _run(capsys, "plant", "example", "fixed-tilt", "--out", str(plant))[0] == 0
    code, _, err = _run(capsys, "plan", str(plant), "--camera", "thermal-640", "--gsd-cm",
                        "3", "--out", str(out), *[a for x in launch for a in ("--launch", x)])
    assert code == 2 and why in err and err.count("\n") == 1
    assert not out.exists()
