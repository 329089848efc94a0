"""What a capture records of the ground: the pose at the shot, the footprint the drone's camera
model sees from it and its GSD, in the sidecar schema; and the simulated camera drawing the
plan's tables at that pose from its simulation-only plant file."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import shapely

import quality
from agent.capture.pipeline import CapturePipeline, frame_ground
from agent.capture.sidecar import read_sidecar
from agent.capture.sources import SIM_PLANT_FILE, Shot, SimCamera, write_sim_plant
from agent.capture.store import CaptureStore
from fleetsim.runner import table_outlines
from survey.camera import PRESETS
from survey.footprints import polygon_from_ring
from survey.geo import EnuFrame
from survey.projection import Pose, footprint
from tests.agent.plans import small_plan

THERMAL = PRESETS["thermal-640"]
PLAN = small_plan(rows=3, camera=THERMAL)


@pytest.fixture
def pool() -> Iterator[ThreadPoolExecutor]:
    with ThreadPoolExecutor(1) as executor:
        yield executor


def over(east: float, north: float, yaw: float = 90.0, alt: float = 32.5) -> Shot:
    lon, lat = PLAN.frame.to_lonlat([[east, north]])[0]
    return Shot("B1-L1-P1", float(lat), float(lon), alt, 1_700_000_000.0, 50.0 + alt, yaw,
                2.0, -1.0, -90.0, shot=3)


def test_the_footprint_is_the_camera_models_at_the_shots_pose() -> None:
    shot = over(0.0, -3.84, yaw=90.0)
    ground = frame_ground(THERMAL, shot)
    assert ground is not None and ground.gsd_cm == pytest.approx(3.0, abs=1e-3)
    seen = polygon_from_ring(PLAN.frame, ground.footprint)
    expected = shapely.Polygon(footprint(THERMAL, Pose(0.0, -3.84, 32.5, 90.0)))
    assert seen.symmetric_difference(expected).area < 0.05  # m² (mm along the edges) of 295
    along, across = THERMAL.footprint_m(32.5)
    minx, miny, maxx, maxy = seen.bounds
    assert (maxx - minx, maxy - miny) == pytest.approx((along, across), abs=0.01)  # heading east
    assert frame_ground(THERMAL, over(0.0, 0.0, yaw=math.nan)) is None  # no heading, no ground
    assert frame_ground(None, shot) is None


async def test_a_capture_records_its_pose_footprint_and_gsd(tmp_path: Path,
                                                           pool: ThreadPoolExecutor) -> None:
    camera = SimCamera("thermal", 640, 512, pool, viewpoint="1", model=THERMAL)
    pipeline = CapturePipeline("1", camera, CaptureStore(tmp_path), quality.defaults("thermal"),
                               pool, model=THERMAL)
    outcome = await pipeline.capture("m1", over(5.0, -3.84))
    (path,) = (tmp_path / "m1").glob("*.json")
    sidecar = read_sidecar(path)
    assert sidecar.file.endswith(".tiff") and sidecar.shot == 3
    assert (sidecar.flight_yaw_deg, sidecar.gimbal_pitch_deg, sidecar.gimbal_yaw_deg) == (
        90.0, -90.0, 90.0)
    assert sidecar.pose_source == "telemetry" and sidecar.abs_alt_m == pytest.approx(82.5)
    assert sidecar.camera is not None and sidecar.camera.name == "thermal-640"
    assert sidecar.gsd_cm == pytest.approx(3.0, abs=1e-3)
    assert outcome.ground is not None
    assert sidecar.footprint == tuple(tuple(p) for p in outcome.ground.footprint)
    assert json.loads(path.read_text())["footprint"][0] == json.loads(
        path.read_text())["footprint"][-1]  # a closed ring


async def test_the_sim_camera_draws_the_plan_tables_where_the_pose_looks(
    tmp_path: Path, pool: ThreadPoolExecutor,
) -> None:
    write_sim_plant(tmp_path, PLAN.frame.origin, table_outlines(PLAN))
    camera = SimCamera("thermal", 640, 512, pool, viewpoint="1", model=THERMAL,
                       plant_file=tmp_path / SIM_PLANT_FILE)
    on_rows = (await camera.grab(over(0.0, 0.0, yaw=0.0))).pixels  # the image's top faces north
    shifted = (await camera.grab(over(0.0, 5.0, yaw=0.0))).pixels
    bare = (await camera.grab(over(0.0, 200.0, yaw=0.0))).pixels  # beyond the plant: ground only
    assert on_rows.shape == (512, 640) and on_rows.dtype == np.uint16
    warm = float(np.percentile(on_rows, 90)) - float(np.percentile(on_rows, 10))
    assert warm > 3 * (float(np.percentile(bare, 90)) - float(np.percentile(bare, 10)))
    rows_on = np.mean(on_rows, axis=1)
    rows_shifted = np.mean(shifted, axis=1)
    shift_px = round(5.0 / 0.03)  # 5 m north at 3 cm/px: the tables move down the image
    assert np.corrcoef(rows_on[:-shift_px], rows_shifted[shift_px:])[0, 1] > 0.9


def test_a_broken_plant_file_is_ignored_not_fatal(tmp_path: Path,
                                                  pool: ThreadPoolExecutor) -> None:
    (tmp_path / SIM_PLANT_FILE).write_text('{"origin": [1, 2], "tables": [[[0, 0]]]}')
    camera = SimCamera("rgb", 64, 64, pool, model=THERMAL, plant_file=tmp_path / SIM_PLANT_FILE)
    assert camera._current_plant() is None
    assert EnuFrame(0.0, 0.0).origin == (0.0, 0.0)
