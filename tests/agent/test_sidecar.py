"""The capture sidecar contract: complete and older sidecars read; malformed ones are
refused with the key and the reason."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from agent.capture.sidecar import MAX_SIDECAR_BYTES, SidecarError, decode_sidecar, read_sidecar
from tests.report.helpers import sidecar_doc

TODAYS_PIPELINE_KEYS = {
    # what agent/capture/pipeline.py wrote before the pose and footprint keys existed
    "capture_id": "d1-wp3-1a2b3c4d", "drone_id": "d1", "waypoint_id": "wp3", "lat": 37.44,
    "lon": -5.98, "rel_alt_m": 20.0, "at": 1_780_300_000.5, "ok": False, "kind": "rgb",
    "scores": {"blur": 0.1, "glare": 0.0}, "reasons": ["blur"], "file": "d1-wp3-1a2b3c4d.png",
}


def _decode(doc: Any) -> Any:
    return decode_sidecar(json.dumps(doc).encode())


def test_a_complete_sidecar_reads_typed() -> None:
    sidecar = _decode(sidecar_doc())
    assert sidecar.camera is not None and sidecar.camera.focal_mm == 13.0
    assert sidecar.footprint is not None and sidecar.footprint[0] == sidecar.footprint[-1]
    assert sidecar.frame_kind == "thermal"
    assert sidecar.gps_altitude_m == sidecar.abs_alt_m


def test_an_older_sidecar_reads_with_the_new_keys_null() -> None:
    sidecar = _decode(TODAYS_PIPELINE_KEYS)
    assert (sidecar.camera, sidecar.footprint, sidecar.abs_alt_m, sidecar.mission_id) == (
        None, None, None, None)
    assert sidecar.frame_kind == "rgb"
    assert sidecar.gps_altitude_m == 20.0  # above home when sea level is unknown
    assert sidecar.reasons == ("blur",)


def test_unknown_keys_are_ignored() -> None:
    assert _decode(sidecar_doc(exposure_ms=8.0)).capture_id == "d1-P1-0001"


@pytest.mark.parametrize(("overrides", "reason"), [
    ({"lat": 91.0}, "lat"),
    ({"lon": "east"}, "lon"),
    ({"at": None}, "at"),
    ({"ok": "yes"}, "ok"),
    ({"rel_alt_m": True}, "rel_alt_m"),
    ({"pose_source": "guess"}, "pose_source"),
    ({"camera": {"name": "x", "kind": "uv"}}, "camera"),
    ({"gsd_cm": -1.0}, "gsd_cm"),
    ({"footprint": [[8.5, 47.3], [8.6, 47.3], [8.6, 47.4], [8.5, 47.4]]}, "not closed"),
    ({"footprint": [[8.5, 47.3], [8.6, 47.3], [8.5, 47.3]]}, "closed ring of 4"),
    ({"footprint": [[8.5, 47.3], [200.0, 47.3], [8.6, 47.4], [8.5, 47.3]]}, "footprint[1]"),
    ({"file": "../../etc/passwd"}, "plain file name"),
    ({"file": ""}, "file: required"),
    ({"capture_id": ""}, "capture_id"),
])
def test_a_malformed_sidecar_is_refused_with_the_key(overrides: dict[str, Any],
                                                      reason: str) -> None:
    with pytest.raises(SidecarError, match=reason.replace("[", r"\[").replace("]", r"\]")):
        _decode(sidecar_doc(**overrides))


def test_a_missing_required_key_is_named() -> None:
    doc = sidecar_doc()
    del doc["drone_id"]
    with pytest.raises(SidecarError, match="drone_id"):
        _decode(doc)


@pytest.mark.parametrize(("data", "reason"), [
    (b"{not json", "not valid JSON"),
    (b"[1, 2]", "object"),
    (b"{}" + b" " * MAX_SIDECAR_BYTES, "more than"),
    (b'{"lat": NaN}', "not valid JSON"),
])
def test_bytes_that_are_no_sidecar_are_refused(data: bytes, reason: str) -> None:
    with pytest.raises(SidecarError, match=reason):
        decode_sidecar(data)


def test_the_file_reader_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "c.json"
    path.write_text(json.dumps(sidecar_doc(lat=-100)))
    with pytest.raises(SidecarError, match=rf"^{path}: .*lat"):
        read_sidecar(path)
    with pytest.raises(SidecarError, match="cannot read"):
        read_sidecar(tmp_path / "absent.json")
