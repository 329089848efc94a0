"""The report's exports read as their tools read them: OpenDroneMap's geo.txt parsed by
ODM's rules, the PV-Hawk layout opened as PV-Hawk opens it, older capture folders, and the
`pvswarm report` command."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from agent.capture.sidecar import read_sidecar
from ground.report import MissionReport, write_report
from pvswarm.main import main
from survey.files import write_plan
from survey.planner import CoveragePlan
from tests.report.helpers import FRAME_SHAPE, START_AT, fly_plan
from tests.survey.helpers import plan_of, small_plant

PVHAWK_TIME = "%Y-%m-%dT%H:%M:%S.%f"


@pytest.fixture(scope="module")
def plan() -> CoveragePlan:
    return plan_of(small_plant())


@pytest.fixture(scope="module")
def flown(plan: CoveragePlan, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    captures = tmp_path_factory.mktemp("flown") / "captures"
    fly_plan(plan, captures, rejected={f"d2-{plan.passes[1].id}-000"})
    return captures, captures.parent / "report"


@pytest.fixture(scope="module")
def report(plan: CoveragePlan, flown: tuple[Path, Path]) -> MissionReport:
    return write_report(flown[0], flown[1], plan=plan, draw_map=False)


def parse_geo_txt(path: Path) -> tuple[str, dict[str, dict[str, Any]]]:
    """geo.txt read by OpenDroneMap's rules (opendm/geo.py): the first line is the SRS; then
    per line, split on whitespace: name, x, y, [z], [yaw pitch roll], [h_acc v_acc]."""
    lines = [line.strip() for line in path.read_text().strip().split("\n")]
    entries = {}
    for line in lines[1:]:
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        assert len(parts) >= 3, f"malformed geo line: {line}"
        entry: dict[str, Any] = {"x": float(parts[1]), "y": float(parts[2]),
                                 "z": float(parts[3]) if len(parts) >= 4 else None}
        if len(parts) >= 7:
            entry["ypr"] = tuple(float(p) for p in parts[4:7])
        entries[parts[0]] = entry
    return lines[0], entries


def test_geo_txt_lists_every_accepted_frame_by_odm_rules(flown: tuple[Path, Path],
                                                         report: MissionReport) -> None:
    srs, entries = parse_geo_txt(flown[1] / "geo.txt")
    assert srs == "EPSG:4326"
    sidecars = {s.file: s for s in map(read_sidecar, flown[0].rglob("*.json"))}
    accepted = {name for name, s in sidecars.items() if s.ok}
    assert set(entries) == accepted and len(accepted) == report.summary["captures_accepted"]
    for name, entry in entries.items():
        s = sidecars[name]
        assert (entry["x"], entry["y"]) == pytest.approx((s.lon, s.lat), abs=1e-8)
        assert entry["z"] == pytest.approx(s.abs_alt_m, abs=1e-3)
        yaw, pitch, roll = entry["ypr"]
        assert pitch == pytest.approx(0.0)  # ODM's convention: 0 looks straight down
        assert yaw == pytest.approx(s.gimbal_yaw_deg % 360, abs=0.01) and roll == 0.0


def test_pvhawk_layout_opens_as_pvhawk_opens_it(flown: tuple[Path, Path],
                                                report: MissionReport) -> None:
    sidecars = {s.file: s for s in map(read_sidecar, flown[0].rglob("*.json"))}
    by_drone: dict[str, list[Any]] = {}
    for s in sorted(sidecars.values(), key=lambda s: s.at):
        if s.ok:
            by_drone.setdefault(s.drone_id, []).append(s)
    total = 0
    for drone, expected in by_drone.items():
        root = flown[1] / "pv-hawk" / drone / "splitted"
        frames = sorted((root / "radiometric").glob("*.tiff"))
        assert [f.name for f in frames] == [f"frame_{i:06d}.tiff" for i in range(len(expected))]
        gps = json.loads((root / "gps" / "gps.json").read_text())
        times = (root / "timestamps.csv").read_text().splitlines()
        assert len(gps) == len(times) == len(frames)
        for frame, position, stamp, s in zip(frames, gps, times, expected, strict=True):
            pixels = cv2.imread(str(frame), cv2.IMREAD_ANYDEPTH)
            assert pixels.dtype == np.uint16 and pixels.shape == FRAME_SHAPE
            original = cv2.imread(str(flown[0] / drone / "m-test" / s.file), cv2.IMREAD_ANYDEPTH)
            assert np.array_equal(pixels, original)
            assert position == pytest.approx([s.lon, s.lat, s.abs_alt_m])
            at = datetime.strptime(stamp, PVHAWK_TIME).replace(tzinfo=UTC).timestamp()
            assert at == pytest.approx(s.at, abs=1e-5)  # UTC, microseconds
        parsed = [datetime.strptime(t, PVHAWK_TIME) for t in times]
        assert parsed == sorted(parsed)  # capture order
        total += len(frames)
    assert total == report.summary["pvhawk_frames"] == report.summary["captures_accepted"]


def _legacy_store(root: Path) -> None:
    """Captures as the store wrote them before frames were geotagged: PNG for RGB, OpenCV's
    TIFF for thermal, and the pipeline's keys only."""
    folder = root / "d1" / "m-old"
    folder.mkdir(parents=True)
    rng = np.random.default_rng(1)
    for k, (kind, suffix) in enumerate([("rgb", "png"), ("thermal", "tiff"),
                                        ("thermal", "png")]):
        ident = f"d1-wp{k}-0000000{k}"
        if kind == "rgb":
            image = rng.integers(0, 256, size=(*FRAME_SHAPE, 3), dtype=np.uint8)
        elif suffix == "tiff":
            image = rng.integers(0, 65535, size=FRAME_SHAPE, dtype=np.uint16)
        else:
            image = rng.integers(0, 256, size=FRAME_SHAPE, dtype=np.uint8)
        cv2.imwrite(str(folder / f"{ident}.{suffix}"), image)
        meta = {"capture_id": ident, "drone_id": "d1", "waypoint_id": f"wp{k}",
                "lat": 37.44 + k * 1e-4, "lon": -5.98, "rel_alt_m": 20.0,
                "at": START_AT + k, "ok": True, "kind": kind, "scores": {"blur": 0.8},
                "reasons": [], "file": f"{ident}.{suffix}"}
        (folder / f"{ident}.json").write_text(json.dumps(meta))


def test_capture_folders_of_the_previous_format_still_report(tmp_path: Path) -> None:
    _legacy_store(tmp_path / "captures")
    report = write_report(tmp_path / "captures", tmp_path / "report")
    s = report.summary
    assert s["captures_accepted"] == 3 and s["frames_without_footprint"] == 3
    _, entries = parse_geo_txt(tmp_path / "report" / "geo.txt")
    assert {e["z"] for e in entries.values()} == {20.0}  # above home: no sea level known
    assert all("ypr" not in e for e in entries.values())  # no attitude recorded
    assert s["pvhawk_frames"] == 1  # the 8-bit thermal PNG is no radiometric frame
    assert any("16-bit" in p["reason"] for p in s["problems"])


def test_pvswarm_report_writes_the_folder_and_prints_the_summary(
        plan: CoveragePlan, flown: tuple[Path, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    plan_path = tmp_path / "plan.geojson"
    write_plan(plan_path, plan)
    out = tmp_path / "out"
    code = main(["report", str(flown[0]), "--plan", str(plan_path), "--out", str(out), "--json",
                 "--irradiance", "720", "--ambient-temp", "21", "--wind", "3.5"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("coverage_fraction", "uncovered_m2", "gsd_cm_max", "gaps", "captures_accepted",
                "captures_rejected", "problems", "warnings", "conditions"):
        assert key in summary, key
    assert summary["conditions"]["wind_m_s"] == 3.5
    for name in ("report.json", "report.txt", "footprints.geojson", "footprints.kml",
                 "routes.geojson", "routes.kml", "geo.txt", "map.png"):
        assert (out / name).is_file(), name
    assert main(["report", str(flown[0]), "--out", str(tmp_path / "text")]) == 0
    assert "captures:" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["report", "/nonexistent/captures"], "not a folder of captures"),
    (["report", ".", "--plan", "/nonexistent/plan.geojson"], "cannot read"),
    (["report", ".", "--irradiance", "5000"], "irradiance_w_m2"),
])
def test_pvswarm_report_refuses_bad_arguments_with_one_line(
        argv: list[str], message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pvswarm report: error:") and message in err
    assert not (tmp_path / "out").exists()
