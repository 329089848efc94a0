"""The capture sidecar: the JSON written beside every frame, the contract between the drone
that captures and every tool that reads captures afterwards (the mission report, the sim).

Keys (one JSON object; unknown keys are ignored, so newer writers stay readable):

* `capture_id`, `drone_id`, `waypoint_id` (strings): the capture, who took it, the pass or
  point it is for; `mission_id` (string or null); `shot` (int >= 0 or null): its index
  along the pass.
* `at`: capture time, UTC epoch seconds.
* `lat`, `lon`: WGS84 position of the camera; `rel_alt_m`: metres above the home
  (take-off) point; `abs_alt_m`: metres above mean sea level, or null when not known.
* `flight_yaw_deg`, `flight_pitch_deg`, `flight_roll_deg`: the vehicle's attitude (yaw in
  compass degrees); `gimbal_pitch_deg`, `gimbal_roll_deg`, `gimbal_yaw_deg`: the camera's
  attitude in the earth frame (pitch -90 = nadir, yaw compass degrees), as DJI's
  `Gimbal*Degree`; each null when not known.
* `pose_source`: "telemetry" (read at the trigger) or "camera" (the camera's own
  CAMERA_IMAGE_CAPTURED), or null.
* `camera`: `name`, `kind` ("rgb"/"thermal"), `width_px`, `height_px`, `pixel_pitch_um`,
  `focal_mm`, `make`, `model` (the last two may be null), or null.
* `footprint`: the ground the frame sees as a closed ring [[lon, lat], ...], or null when
  unknown (a point mission without a camera model); `gsd_cm`: the ground sampling distance
  at the frame's centre, or null.
* `ok`, `reasons`, `scores`: the onboard quality verdict; `kind`: the frame's kind as
  scored ("rgb"/"thermal", what older sidecars carry).
* `file`: the frame's file name, in the sidecar's folder.

`read_sidecar` and `parse_sidecar` return a typed `Sidecar` or raise `SidecarError` saying
which key is wrong and why; sidecars written before the pose, camera and footprint keys
existed read with those keys as null.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

MAX_SIDECAR_BYTES = 1024 * 1024
MAX_ID_CHARS = 256
MAX_FOOTPRINT_POSITIONS = 1024
MIN_RING_POSITIONS = 4
"""A closed ring of a triangle: three corners and the first again."""

FrameKind = Literal["rgb", "thermal"]
PoseSource = Literal["telemetry", "camera"]
Ident = Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_ID_CHARS)]
Latitude = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
Longitude = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]
Altitude = Annotated[float, msgspec.Meta(ge=-1000.0, le=20_000.0)]
Angle = Annotated[float, msgspec.Meta(ge=-360.0, le=360.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0, le=1e6)]
Pixels = Annotated[int, msgspec.Meta(ge=1, le=100_000)]
EpochSeconds = Annotated[float, msgspec.Meta(ge=0.0, le=1e11)]
Label = Annotated[str, msgspec.Meta(max_length=MAX_ID_CHARS)]


class SidecarError(ValueError):
    """A sidecar that cannot be used: where it is, then which key is wrong and why."""


class CameraInfo(msgspec.Struct, frozen=True, kw_only=True):
    """The camera that took the frame: enough for EXIF and for photogrammetry tools."""

    name: Label
    kind: FrameKind
    width_px: Pixels
    height_px: Pixels
    pixel_pitch_um: Positive
    focal_mm: Positive
    make: Label | None = None
    model: Label | None = None


class Sidecar(msgspec.Struct, frozen=True, kw_only=True):
    """One capture's record (see the module's table)."""

    capture_id: Ident
    drone_id: Ident
    waypoint_id: Ident
    lat: Latitude
    lon: Longitude
    rel_alt_m: Altitude
    at: EpochSeconds
    ok: bool
    reasons: tuple[Annotated[str, msgspec.Meta(max_length=4096)], ...] = ()
    scores: dict[str, float] = msgspec.field(default_factory=dict)
    file: Label = ""
    mission_id: Ident | None = None
    shot: Annotated[int, msgspec.Meta(ge=0)] | None = None
    abs_alt_m: Altitude | None = None
    flight_yaw_deg: Angle | None = None
    flight_pitch_deg: Angle | None = None
    flight_roll_deg: Angle | None = None
    gimbal_pitch_deg: Angle | None = None
    gimbal_roll_deg: Angle | None = None
    gimbal_yaw_deg: Angle | None = None
    pose_source: PoseSource | None = None
    camera: CameraInfo | None = None
    footprint: tuple[tuple[float, float], ...] | None = None
    gsd_cm: Positive | None = None
    kind: FrameKind | None = None

    @property
    def frame_kind(self) -> FrameKind | None:
        """rgb or thermal: the camera's kind, else the kind the frame was scored as."""
        return self.camera.kind if self.camera is not None else self.kind

    @property
    def gps_altitude_m(self) -> float:
        """The altitude written to EXIF, geo.txt and PV-Hawk's gps.json: above mean sea level
        when known, else above the home point (every frame of a flight then shares one
        reference, which is what reconstruction needs)."""
        return self.abs_alt_m if self.abs_alt_m is not None else self.rel_alt_m

    def to_document(self) -> dict[str, Any]:
        """The JSON-ready mapping (every key, nulls included)."""
        doc: dict[str, Any] = msgspec.to_builtins(self)
        return doc


def nulls_for_non_finite(meta: Mapping[str, Any]) -> dict[str, Any]:
    """`meta` with NaN and infinite top-level numbers as null: what an autopilot reports for
    a value it does not know (MAVSDK's NaN altitude) becomes JSON's "unknown", not invalid
    JSON."""
    return {key: None if isinstance(value, float) and not math.isfinite(value) else value
            for key, value in meta.items()}


def _check_footprint(ring: tuple[tuple[float, float], ...]) -> None:
    if not MIN_RING_POSITIONS <= len(ring) <= MAX_FOOTPRINT_POSITIONS:
        raise SidecarError(f"footprint: a closed ring of {MIN_RING_POSITIONS} to "
                           f"{MAX_FOOTPRINT_POSITIONS} [lon, lat] positions, got {len(ring)}")
    for k, (lon, lat) in enumerate(ring):
        if not (math.isfinite(lon) and math.isfinite(lat)
                and -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
            raise SidecarError(f"footprint[{k}]: [{lon}, {lat}] is not a WGS84 [lon, lat]")
    if ring[0] != ring[-1]:
        raise SidecarError("footprint: the ring is not closed (last position differs from "
                           "the first)")


def _check(sidecar: Sidecar) -> Sidecar:
    numbers = [sidecar.lat, sidecar.lon, sidecar.rel_alt_m, sidecar.at,
               *sidecar.scores.values()]
    if not all(math.isfinite(v) for v in numbers):
        raise SidecarError("a position, time or score is not a finite number")
    if sidecar.file and (Path(sidecar.file).name != sidecar.file or sidecar.file.startswith(".")):
        raise SidecarError(f"file: {sidecar.file!r} is not a plain file name in the "
                           "sidecar's folder")
    if sidecar.footprint is not None:
        _check_footprint(sidecar.footprint)
    return sidecar


def _where(exc: msgspec.ValidationError) -> str:
    """msgspec's message with its `$.key` path made readable."""
    text = str(exc)
    return text.replace(" - at `$.", " - at `").replace(" - at `$`", "")


def parse_sidecar(doc: Mapping[str, Any]) -> Sidecar:
    """A typed sidecar from a decoded mapping (what the capture pipeline builds)."""
    if not isinstance(doc, Mapping):
        raise SidecarError(f"not a JSON object but {type(doc).__name__}")
    try:
        sidecar = msgspec.convert(dict(doc), Sidecar)
    except msgspec.ValidationError as exc:
        raise SidecarError(_where(exc)) from None
    return _check(sidecar)


def decode_sidecar(data: bytes) -> Sidecar:
    """A typed sidecar from JSON bytes; SidecarError says why it is refused."""
    if len(data) > MAX_SIDECAR_BYTES:
        raise SidecarError(f"{len(data)} bytes, more than the {MAX_SIDECAR_BYTES} accepted")
    try:
        sidecar = msgspec.json.decode(data, type=Sidecar)
    except msgspec.ValidationError as exc:
        raise SidecarError(_where(exc)) from None
    except msgspec.DecodeError as exc:
        raise SidecarError(f"not valid JSON ({exc})") from None
    if not sidecar.file:
        raise SidecarError("file: required (the frame's file name)")
    return _check(sidecar)


def read_sidecar(path: Path) -> Sidecar:
    """The sidecar at `path`; SidecarError starts with the path and says what is wrong."""
    try:
        with path.open("rb") as handle:
            data = handle.read(MAX_SIDECAR_BYTES + 1)
    except OSError as exc:
        raise SidecarError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return decode_sidecar(data)
    except SidecarError as exc:
        raise SidecarError(f"{path}: {exc}") from None
