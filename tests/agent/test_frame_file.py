"""Frames written by the capture path, read back by exiftool (one call for the batch) and
by OpenCV: GPS within a metre of the sidecar, capture time, camera tags, DJI XMP, 16-bit
radiometric values intact."""

from __future__ import annotations

import io
import json
import math
import xml.etree.ElementTree as ET
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pymap3d
import pytest
from PIL import Image
from structlog.testing import capture_logs

from agent.capture.frame_file import JPEG_QUALITY, write_frame
from agent.capture.geotag import DJI_NAMESPACE, RDF_NAMESPACE, dms, focal_35mm, xmp_packet
from agent.capture.sidecar import parse_sidecar, read_sidecar
from agent.capture.store import CaptureStore
from tests.exiftool import read_tags
from tests.report.helpers import sidecar_doc

Case = tuple[dict[str, Any], dict[str, Any]]
DJI_TAGS = {
    "AbsoluteAltitude": "abs_alt_m", "RelativeAltitude": "rel_alt_m",
    "GimbalPitchDegree": "gimbal_pitch_deg", "GimbalRollDegree": "gimbal_roll_deg",
    "GimbalYawDegree": "gimbal_yaw_deg", "FlightYawDegree": "flight_yaw_deg",
    "FlightPitchDegree": "flight_pitch_deg", "FlightRollDegree": "flight_roll_deg",
}
CASES: dict[str, dict[str, Any]] = {
    # name: sidecar overrides (positions in all four hemispheres, altitudes above/below sea)
    "rgb-ne": {"lat": 47.3769123, "lon": 8.5417456, "camera": {
        "name": "rgb-20mp", "kind": "rgb", "width_px": 5472, "height_px": 3648,
        "pixel_pitch_um": 2.4, "focal_mm": 8.8, "make": "Acme", "model": "RGB-20"}},
    "thermal-sw": {"lat": -33.8688123, "lon": -70.6482954, "abs_alt_m": -12.25,
                   "flight_yaw_deg": 270.0, "gimbal_yaw_deg": 271.5, "gimbal_pitch_deg": -85.0,
                   "flight_roll_deg": 1.25, "flight_pitch_deg": -2.5},
    "grey-no-amsl": {"lat": 37.4419, "lon": -5.9875, "abs_alt_m": None,
                     "at": 1_780_300_000.999},
}


def _frame(name: str) -> np.ndarray:
    rng = np.random.default_rng(len(name))
    if name.startswith("rgb"):
        return rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
    if name.startswith("grey"):
        return rng.integers(0, 256, size=(48, 64), dtype=np.uint8)
    return rng.integers(0, 65535, size=(48, 64), dtype=np.uint16)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict[str, Any]]]:
    folder = tmp_path_factory.mktemp("frames")
    out = {}
    for name, overrides in CASES.items():
        meta = sidecar_doc(capture_id=name, **overrides)
        del meta["file"]
        out[name] = (write_frame(folder, name, _frame(name), meta), meta)
    return out


@pytest.fixture(scope="module")
def tags(written: dict[str, tuple[Path, dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    return read_tags([path for path, _ in written.values()])


@pytest.fixture(params=list(CASES))
def case(request: pytest.FixtureRequest, written: dict[str, tuple[Path, dict[str, Any]]],
         tags: dict[str, dict[str, Any]]) -> Case:
    """(the sidecar meta, the tags exiftool read) of one written frame."""
    path, meta = written[request.param]
    return meta, tags[path.name]


def test_rgb_is_jpeg_and_thermal_is_a_16_bit_single_channel_tiff(
        written: dict[str, tuple[Path, dict[str, Any]]], tags: dict[str, dict[str, Any]]) -> None:
    assert tags["rgb-ne.jpg"]["File:FileType"] == "JPEG"
    assert tags["grey-no-amsl.jpg"]["File:FileType"] == "JPEG"
    thermal = tags["thermal-sw.tiff"]
    assert thermal["File:FileType"] == "TIFF"
    assert thermal["IFD0:BitsPerSample"] == 16
    assert thermal.get("IFD0:SamplesPerPixel", 1) == 1
    assert thermal["IFD0:PhotometricInterpretation"] == 1  # grey, min-is-black


def test_gps_lies_within_a_metre_of_the_sidecar(case: Case) -> None:
    meta, t = case
    e, n, _ = pymap3d.geodetic2enu(t["Composite:GPSLatitude"], t["Composite:GPSLongitude"], 0.0,
                                   meta["lat"], meta["lon"], 0.0)
    assert math.hypot(e, n) < 0.01  # well within the 1 m asked
    assert t["GPS:GPSLatitudeRef"] == ("N" if meta["lat"] >= 0 else "S")
    assert t["GPS:GPSLongitudeRef"] == ("E" if meta["lon"] >= 0 else "W")
    expected_alt = meta["abs_alt_m"] if meta["abs_alt_m"] is not None else meta["rel_alt_m"]
    assert t["Composite:GPSAltitude"] == pytest.approx(expected_alt, abs=0.001)
    assert t["GPS:GPSAltitudeRef"] == (0 if expected_alt >= 0 else 1)


def test_capture_time_and_camera_are_tagged(case: Case) -> None:
    meta, t = case
    millis = round(meta["at"] * 1000)
    when = datetime.fromtimestamp(millis // 1000, UTC)
    assert t["ExifIFD:DateTimeOriginal"] == when.strftime("%Y:%m:%d %H:%M:%S")
    assert t["Composite:SubSecDateTimeOriginal"] == (
        f"{when.strftime('%Y:%m:%d %H:%M:%S')}.{millis % 1000:03d}+00:00")
    assert t["Composite:GPSDateTime"].startswith(when.strftime("%Y:%m:%d %H:%M:%S"))
    camera = meta["camera"]
    assert t["IFD0:Make"] == camera["make"]
    assert t["IFD0:Model"] == camera["model"]
    assert t["ExifIFD:FocalLength"] == pytest.approx(camera["focal_mm"])
    assert t["ExifIFD:FocalLengthIn35mmFormat"] == focal_35mm(
        camera["width_px"], camera["height_px"], camera["pixel_pitch_um"], camera["focal_mm"])
    assert t["Composite:ImageSize"] == "64 48"
    assert t["ExifIFD:FocalPlaneXResolution"] == pytest.approx(
        10_000 / camera["pixel_pitch_um"], rel=1e-5)


def test_dji_xmp_holds_the_pose_as_dji_writes_it(case: Case) -> None:
    meta, t = case
    for tag, key in DJI_TAGS.items():
        read = t.get(f"XMP-drone-dji:{tag}")
        if meta[key] is None:
            assert read is None, tag
            continue
        expected = meta[key]
        if "Yaw" in tag:
            expected = (expected + 180.0) % 360.0 - 180.0  # DJI's -180..180
        assert float(read) == pytest.approx(expected, abs=0.005), tag
        if isinstance(read, str):  # exiftool keeps "+32.50" as text, plain numbers as numbers
            assert read == f"{expected:+.2f}", tag


def test_xmp_packet_is_rdf_with_signed_two_decimal_attributes() -> None:
    sidecar = parse_sidecar(sidecar_doc(rel_alt_m=32.5, gimbal_pitch_deg=-90.0))
    packet = xmp_packet(sidecar).decode()
    assert packet.startswith("<?xpacket begin=") and packet.endswith('<?xpacket end="w"?>')
    body = packet[packet.index("<x:xmpmeta"):packet.index("<?xpacket end")]
    description = ET.fromstring(body).find(f"{{{RDF_NAMESPACE}}}RDF/{{{RDF_NAMESPACE}}}Description")
    assert description is not None
    assert description.get(f"{{{DJI_NAMESPACE}}}RelativeAltitude") == "+32.50"
    assert description.get(f"{{{DJI_NAMESPACE}}}GimbalPitchDegree") == "-90.00"


def test_thermal_values_are_kept_bit_for_bit(
        written: dict[str, tuple[Path, dict[str, Any]]]) -> None:
    path, _ = written["thermal-sw"]
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint16 and back.ndim == 2
    assert np.array_equal(back, _frame("thermal-sw"))


def test_jpeg_quality_is_at_least_90(written: dict[str, tuple[Path, dict[str, Any]]]) -> None:
    path, _ = written["rgb-ne"]
    ours = Image.open(path).quantization  # type: ignore[attr-defined]
    reference = io.BytesIO()
    Image.fromarray(_frame("rgb-ne")).save(reference, "JPEG", quality=90)
    at_90 = Image.open(reference).quantization  # type: ignore[attr-defined]
    assert JPEG_QUALITY >= 90
    for table in ours:
        assert all(a <= b for a, b in zip(ours[table], at_90[table], strict=True))


def test_dms_rationals_never_round_up_to_sixty_seconds() -> None:
    degrees, minutes, seconds = dms(47.99999999999)
    assert float(seconds) < 60 and float(minutes) < 60
    assert float(degrees) + float(minutes) / 60 + float(seconds) / 3600 == pytest.approx(
        47.99999999999, abs=1e-9)


def test_meta_that_is_no_sidecar_still_saves_the_frame_untagged(tmp_path: Path) -> None:
    with capture_logs() as logs:
        path = write_frame(tmp_path, "c1", _frame("rgb"), {"capture_id": "c1", "lat": "north"})
    assert path.name == "c1.jpg"
    assert Image.open(path).getexif().get_ifd(0x8825) == {}
    warning = next(e for e in logs if e["event"] == "frame_not_geotagged")
    assert "lat" in warning["reason"] or "drone_id" in warning["reason"]


def test_a_16_bit_colour_frame_is_kept_losslessly_as_png(tmp_path: Path) -> None:
    frame = np.full((8, 8, 3), 40_000, dtype=np.uint16)
    meta = sidecar_doc()
    del meta["file"]
    path = write_frame(tmp_path, "c2", frame, meta)
    assert path.suffix == ".png"
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).max() == 40_000


def test_the_store_writes_a_sidecar_the_reader_takes(tmp_path: Path) -> None:
    meta = sidecar_doc()
    del meta["file"], meta["mission_id"]
    path = CaptureStore(tmp_path).save("m1", meta["capture_id"], _frame("thermal"), meta)
    sidecar = read_sidecar(path.with_suffix(".json"))
    assert sidecar.file == path.name and sidecar.mission_id == "m1"
    assert json.loads(path.with_suffix(".json").read_text())["camera"]["kind"] == "thermal"
    assert not list(tmp_path.rglob(".*"))  # no temporary file left behind


def test_an_unknown_altitude_reported_as_nan_is_stored_as_null(tmp_path: Path) -> None:
    meta = sidecar_doc(abs_alt_m=float("nan"))
    del meta["file"]
    path = CaptureStore(tmp_path).save("m1", meta["capture_id"], _frame("thermal"), meta)
    sidecar = read_sidecar(path.with_suffix(".json"))
    assert sidecar.abs_alt_m is None and sidecar.gps_altitude_m == sidecar.rel_alt_m
    assert Image.open(path).getexif().get_ifd(0x8825) != {}  # still geotagged
