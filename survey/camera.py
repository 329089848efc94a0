"""Camera models and the pinhole relations between them, the ground resolution and the flight.

With pixel pitch p, focal length f, altitude above ground h and an image of W x H pixels:

* ground sampling distance  GSD = h * p / f            (metres per pixel, nadir)
* altitude for a GSD        h   = GSD * f / p
* footprint                 across = W * GSD, along = H * GSD
  (the image's long side, its width, lies across the flight line; its top edge faces the
  direction of flight)
* blur-limited ground speed v = smear_px * GSD / t_exp
  (t_exp is the exposure, or a microbolometer's thermal time constant; moving v for t_exp
  smears the image by smear_px pixels)

Worked example, preset `thermal-640` (640 x 512, 12 µm, 13 mm, 8 ms) at 3 cm/px:
h = 0.03 * 0.013 / 12e-6 = 32.5 m; footprint 19.2 m across x 15.36 m along;
at most half a pixel of smear: v = 0.5 * 0.03 / 0.008 = 1.875 m/s.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

CameraKind = Literal["rgb", "thermal"]
DEFAULT_SMEAR_PX = 0.5


@dataclass(frozen=True)
class CameraModel:
    """A frame camera: sensor size in pixels, pixel pitch, lens, and exposure time."""

    name: str
    kind: CameraKind
    width_px: int
    height_px: int
    pixel_pitch_um: float
    focal_mm: float
    exposure_ms: float

    def __post_init__(self) -> None:
        if self.kind not in ("rgb", "thermal"):
            raise ValueError(f"kind: {self.kind!r} is not rgb or thermal")
        for key in ("width_px", "height_px"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 20_000:
                raise ValueError(f"{key}: {value!r} is not a whole number in 16..20000")
        for key, low, high in (("pixel_pitch_um", 0.5, 100.0), ("focal_mm", 1.0, 1000.0),
                               ("exposure_ms", 0.01, 100.0)):
            value = getattr(self, key)
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or not low <= value <= high):
                raise ValueError(f"{key}: {value!r} is not a number in {low:g}..{high:g}")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (the pinhole's scale)."""
        return self.focal_mm * 1000.0 / self.pixel_pitch_um

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Field of view (across, along) in degrees."""
        return (math.degrees(2 * math.atan(self.width_px / 2 / self.focal_px)),
                math.degrees(2 * math.atan(self.height_px / 2 / self.focal_px)))

    def gsd_m(self, altitude_m: float) -> float:
        """Ground sampling distance (m/px) straight below the camera at `altitude_m`."""
        return altitude_m / self.focal_px

    def altitude_for_gsd(self, gsd_m: float) -> float:
        """The height above ground that gives `gsd_m` metres per pixel at nadir."""
        return gsd_m * self.focal_px

    def footprint_m(self, altitude_m: float) -> tuple[float, float]:
        """Nadir footprint (along, across) in metres at `altitude_m`."""
        gsd = self.gsd_m(altitude_m)
        return (self.height_px * gsd, self.width_px * gsd)

    def max_speed_m_s(self, altitude_m: float, smear_px: float = DEFAULT_SMEAR_PX) -> float:
        """The ground speed that smears a frame by `smear_px` pixels during the exposure."""
        return smear_px * self.gsd_m(altitude_m) / (self.exposure_ms / 1000.0)


PRESETS: dict[str, CameraModel] = {
    "thermal-640": CameraModel("thermal-640", "thermal", 640, 512, 12.0, 13.0, 8.0),
    "rgb-20mp": CameraModel("rgb-20mp", "rgb", 5472, 3648, 2.4, 8.8, 1.0),
}
CAMERA_KEYS = ("kind", "width_px", "height_px", "pixel_pitch_um", "focal_mm", "exposure_ms")


def camera_from_mapping(table: Mapping[str, Any], name: str = "custom") -> CameraModel:
    """A camera from a TOML table with CAMERA_KEYS; ValueError names the key that is wrong."""
    unknown = sorted(set(table) - set(CAMERA_KEYS) - {"name"})
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown camera key (expected {', '.join(CAMERA_KEYS)})")
    missing = [k for k in CAMERA_KEYS if k not in table]
    if missing:
        raise ValueError(f"{missing[0]}: required")
    label = table.get("name", name)
    return CameraModel(str(label), table["kind"], table["width_px"], table["height_px"],
                       table["pixel_pitch_um"], table["focal_mm"], table["exposure_ms"])


def camera_preset(name: str) -> CameraModel:
    """A named preset; ValueError lists the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"camera {name!r} is not a preset ({', '.join(PRESETS)}) "
                         "or a TOML file") from None


def camera_from_table(table: Mapping[str, Any], name: str = "custom") -> CameraModel:
    """A camera from a TOML table: `preset = NAME`, or the CAMERA_KEYS; a `[camera]` table
    inside it (an agent config) is used when present."""
    inner = table.get("camera")
    if isinstance(inner, Mapping):
        table = inner
    if "preset" in table:
        extra = sorted(set(table) - {"preset", "name"})
        if extra:
            raise ValueError(f"{extra[0]}: a camera given by preset takes no other keys")
        preset = table["preset"]
        if not isinstance(preset, str):
            raise ValueError(f"preset: {preset!r} is not a preset name")
        return camera_preset(preset)
    return camera_from_mapping(table, name)


def camera_from_toml(text: str, name: str = "custom") -> CameraModel:
    """A camera from TOML text (see camera_from_table); ValueError says what is wrong."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"not valid TOML ({exc})") from None
    return camera_from_table(table, name)
