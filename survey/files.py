"""The file edge of `survey`, its only I/O: reading plants (GeoJSON, KML, KMZ), cameras
(a preset name or a TOML file) and plan files within the bounds of `survey.limits`, and
writing plans and other GeoJSON atomically. Every failure is a FileProblem whose message
starts with the path and says why."""

from __future__ import annotations

import io
import json
import os
import secrets
import zipfile
from pathlib import Path
from typing import Any

from survey.bounded import MalformedInput, check_size, load_json, load_xml
from survey.camera import PRESETS, CameraModel, camera_from_toml, camera_preset
from survey.kml import kml_features
from survey.limits import MAX_FILE_BYTES
from survey.plan_doc import PlanDocumentError, plan_from_document, plan_to_document
from survey.planner import CoveragePlan
from survey.plant import Plant, PlantError, plant_from_features, plant_from_geojson

KML_SUFFIXES = (".kml",)
KMZ_SUFFIXES = (".kmz",)
KMZ_MAIN = "doc.kml"
MAX_CAMERA_FILE_BYTES = 64 * 1024


class FileProblem(ValueError):
    """A file that cannot be used: the path, then what is wrong."""


def read_bytes(path: str | Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """The whole file, refused unread when it is larger than `limit`."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > limit:
                raise FileProblem(f"{p}: {size} bytes, more than the {limit} accepted")
            data = f.read(limit + 1)
    except OSError as exc:
        raise FileProblem(f"{p}: cannot read ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise FileProblem(f"{p}: more than the {limit} bytes accepted")
    return data


def _text(path: Path, data: bytes) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FileProblem(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _kmz_main(path: Path, data: bytes) -> bytes:
    """The main KML of a KMZ (doc.kml, else the first .kml at its root), size-checked."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            names = [i for i in archive.infolist() if i.filename.lower().endswith(".kml")
                     and "/" not in i.filename]
            main = next((i for i in names if i.filename.lower() == KMZ_MAIN), None) or (
                names[0] if names else None)
            if main is None:
                raise FileProblem(f"{path}: the KMZ holds no .kml at its root")
            check_size(main.file_size)
            with archive.open(main) as f:
                inner = f.read(MAX_FILE_BYTES + 1)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError) as exc:
        raise FileProblem(f"{path}: not a readable KMZ ({exc})") from None
    except MalformedInput as exc:
        raise FileProblem(f"{path}: {exc}") from None
    if len(inner) > MAX_FILE_BYTES:
        raise FileProblem(f"{path}: its KML unpacks to more than {MAX_FILE_BYTES} bytes")
    return inner


def read_plant(path: str | Path) -> Plant:
    """A plant from GeoJSON, KML or KMZ (by extension; KML also when the text starts with
    '<'). FileProblem names the file, the feature and the reason."""
    p = Path(path)
    data = read_bytes(p)
    suffix = p.suffix.lower()
    try:
        if suffix in KMZ_SUFFIXES:
            return plant_from_features(kml_features(load_xml(_kmz_main(p, data))))
        if suffix in KML_SUFFIXES or data.lstrip()[:1] == b"<":
            return plant_from_features(kml_features(load_xml(data)))
        return plant_from_geojson(load_json(_text(p, data)))
    except (MalformedInput, PlantError) as exc:
        raise FileProblem(f"{p}: {exc}") from None


def read_camera(spec: str) -> CameraModel:
    """A camera preset by name, or a camera TOML file (see survey.camera)."""
    if spec in PRESETS:
        return camera_preset(spec)
    p = Path(spec)
    if not p.suffix and not p.exists():
        try:
            return camera_preset(spec)
        except ValueError as exc:
            raise FileProblem(str(exc)) from None
    data = read_bytes(p, MAX_CAMERA_FILE_BYTES)
    try:
        return camera_from_toml(_text(p, data), name=p.stem)
    except ValueError as exc:
        raise FileProblem(f"{p}: camera {exc}") from None


def read_plan(path: str | Path) -> CoveragePlan:
    """A coverage plan file written by `pvswarm plan`."""
    p = Path(path)
    try:
        return plan_from_document(load_json(_text(p, read_bytes(p))))
    except (MalformedInput, PlanDocumentError) as exc:
        raise FileProblem(f"{p}: {exc}") from None


def write_json(path: str | Path, doc: Any) -> None:
    """Write `doc` as JSON, atomically (a reader never sees half a file)."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{secrets.token_hex(4)}.tmp")
    try:
        with tmp.open("x", encoding="utf-8") as f:
            json.dump(doc, f, separators=(",", ":"))
            f.write("\n")
        os.replace(tmp, p)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise FileProblem(f"{p}: cannot write ({exc.strerror or exc})") from None


def write_plan(path: str | Path, plan: CoveragePlan) -> None:
    write_json(path, plan_to_document(plan))
