"""Render a synthetic capture: scene → glare → optics → exposure → sensor noise → pixels.

The order is the physical one: a sun reflection is part of the scene, so it is blurred by
the lens and by motion like everything else, and the sensor adds noise after the optics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.synth import optics
from quality.synth.scene import Scene, random_scene, rgb_radiance, thermal_kelvin

Kind = Literal["rgb", "thermal"]

NOMINAL_RGB_NOISE = 0.004    # linear fraction of full scale
NOMINAL_NETD_K = 0.05        # a typical uncooled microbolometer


@dataclass(frozen=True)
class Glare:
    """A specular sun reflection: centre (fractions of the frame), size and brightness."""

    x: float
    y: float
    radius: float = 0.03   # core sigma, fraction of the frame's long side
    intensity: float = 3.0  # peak radiance in units of white; > 1 saturates


@dataclass(frozen=True)
class Defects:
    """Capture defects to render; the default is a good capture.

    `noise` is the sensor noise sigma (RGB: linear fraction of full scale; thermal: NETD
    in kelvin); None means the camera's nominal noise. `exposure_ev` and `glare` apply to
    RGB; `lens_cap` (a flat frame, as from a closed NUC shutter) and `saturated` (the
    fraction of pixels driven past the sensor's maximum count) apply to thermal.
    """

    motion_px: float = 0.0
    motion_angle_deg: float = 0.0
    defocus_px: float = 0.0
    glare: tuple[Glare, ...] = ()
    exposure_ev: float = 0.0
    noise: float | None = None
    lens_cap: bool = False
    saturated: float = 0.0

    def check(self, kind: Kind) -> None:
        """Raise ValueError for values out of range or defects that the kind cannot have."""
        if self.motion_px < 0 or self.defocus_px < 0 or (self.noise is not None and self.noise < 0):
            raise ValueError("defects: motion_px, defocus_px and noise must be >= 0")
        if not 0.0 <= self.saturated < 1.0:
            raise ValueError(f"defects: saturated must be in [0, 1), got {self.saturated}")
        if kind == "thermal" and (self.glare or self.exposure_ev):
            raise ValueError("defects: glare and exposure_ev apply to rgb frames only")
        if kind == "rgb" and (self.lens_cap or self.saturated):
            raise ValueError("defects: lens_cap and saturated apply to thermal frames only")


def _apply_optics(image: optics.FloatImage, sigma: float, d: Defects) -> optics.FloatImage:
    image = optics.gaussian(image, sigma)
    image = optics.defocus(image, d.defocus_px)
    return optics.motion_blur(image, d.motion_px, d.motion_angle_deg)


def expose_rgb(radiance: optics.FloatImage | list[optics.FloatImage], optics_sigma: float,
               defects: Defects, rng: np.random.Generator) -> NDArray[np.uint8]:
    """Linear RGB scene radiance (white paint ≈ 0.9; H×W×3, or a list of three H×W planes)
    to an 8-bit capture: sun glare, the camera's point spread, defocus and motion,
    auto-exposure (a random gain, shifted by `defects.exposure_ev`), sensor noise and
    display encoding. Works plane by plane (OpenCV filters separate planes several times
    faster than interleaved channels), in place: the planes given are consumed."""
    planes = ([np.asarray(p, np.float32) for p in cv2.split(radiance)]
              if isinstance(radiance, np.ndarray) else list(radiance))
    height, width = planes[0].shape
    for g in defects.glare:
        spot = optics.glare_map(height, width, x=g.x, y=g.y, radius=g.radius,
                                intensity=g.intensity)
        for p in planes:
            cv2.add(p, spot, dst=p)
    for p in planes:  # the lens's own point spread, in place (a fresh frame-sized array
        # costs its page faults: a tenth of a second per plane at 20 MP)
        if optics_sigma > 0.0:
            cv2.GaussianBlur(p, (0, 0), optics_sigma, dst=p, borderType=cv2.BORDER_REFLECT)
    planes = [_apply_optics(p, 0.0, defects) for p in planes]
    gain = float(rng.uniform(0.9, 1.25)) * 2.0**defects.exposure_ev
    sigma = NOMINAL_RGB_NOISE if defects.noise is None else defects.noise
    return optics.srgb_encode(planes, gain=gain, noise_sigma=sigma, rng=rng)


def render_rgb(scene: Scene, width: int, height: int, defects: Defects,
               rng: np.random.Generator) -> NDArray[np.uint8]:
    """An 8-bit RGB capture (R, G, B order) of `scene`."""
    return expose_rgb(rgb_radiance(scene, width, height), scene.optics_sigma, defects, rng)


def lens_cap_kelvin(height: int, width: int, temp_c: float) -> optics.FloatImage:
    """What a capped lens or a closed NUC shutter shows: the housing's temperature with a
    faint vignette."""
    vignette = optics.glare_map(height, width, x=0.5, y=0.5, radius=0.4, intensity=0.3)
    return np.asarray(np.float32(temp_c) + vignette, np.float32)


def expose_thermal(kelvin: optics.FloatImage, optics_sigma: float, defects: Defects,
                   rng: np.random.Generator, *, counts_per_k: float, offset_counts: float,
                   bits: int = 16) -> NDArray[np.uint8 | np.uint16]:
    """Apparent temperature (°C) to a radiometric capture: the optics, defocus and motion
    (skipped for a lens-cap frame, which has no scene), the core's linear response
    (`offset_counts + counts_per_k` per °C), NETD noise and a column pattern, sensor
    saturation, then 16-bit raw counts or an 8-bit auto-gain preview."""
    if not defects.lens_cap:
        kelvin = _apply_optics(kelvin, optics_sigma, defects)
    width: int = kelvin.shape[1]
    counts = np.float32(offset_counts) + kelvin * np.float32(counts_per_k)
    netd = NOMINAL_NETD_K if defects.noise is None else defects.noise
    counts = optics.add_noise(counts, netd * counts_per_k, rng)
    column_pattern = rng.normal(0.0, 0.3 * netd * counts_per_k, width).astype(np.float32)
    counts += column_pattern[None, :]
    if defects.saturated > 0.0:
        ceiling = float(np.quantile(counts, 1.0 - defects.saturated))
        counts = np.minimum(counts, np.float32(ceiling))
    if bits == 8:
        lo, hi = np.percentile(counts, [0.5, 99.5])
        scaled = (counts - lo) * np.float32(255.0 / max(hi - lo, 1.0))
        return np.asarray(np.clip(np.rint(scaled), 0, 255), np.uint8)
    if bits != 16:
        raise ValueError(f"bits must be 8 or 16, got {bits}")
    return np.asarray(np.clip(np.rint(counts), 0, 65535), np.uint16)


def render_thermal(scene: Scene, width: int, height: int, defects: Defects, *,
                   rng: np.random.Generator, bits: int = 16) -> NDArray[np.uint8 | np.uint16]:
    """A radiometric thermal capture: 16-bit raw counts, or an 8-bit auto-gain preview."""
    if defects.lens_cap:
        kelvin = lens_cap_kelvin(height, width, scene.ground_temp_c)
    else:
        kelvin = thermal_kelvin(scene, width, height, rng)
    counts_per_k = float(rng.uniform(15.0, 70.0))
    offset = float(rng.uniform(3000.0, 20000.0))
    return expose_thermal(kelvin, scene.optics_sigma, defects, rng, counts_per_k=counts_per_k,
                          offset_counts=offset, bits=bits)


def render(kind: Kind, width: int = 640, height: int = 512, *, seed: int = 0,
           defects: Defects | None = None, scene: Scene | None = None,
           bits: int = 16) -> NDArray[np.uint8 | np.uint16]:
    """A synthetic nadir capture of a PV plant, the same for the same arguments.

    RGB: H×W×3 uint8. Thermal: H×W uint16 raw counts (`bits=16`) or an 8-bit preview.
    The scene is drawn from `seed` unless given; defects default to none.
    """
    if kind not in ("rgb", "thermal"):
        raise ValueError(f"kind must be 'rgb' or 'thermal', got {kind!r}")
    if not (16 <= width <= 10000 and 16 <= height <= 10000):
        raise ValueError(f"frame size {width}x{height} out of range 16..10000")
    defects = defects or Defects()
    defects.check(kind)
    rng = np.random.default_rng(seed)
    if scene is None:
        scene = random_scene(width, height, rng, thermal=kind == "thermal")
    if kind == "rgb":
        return render_rgb(scene, width, height, defects, rng)
    return render_thermal(scene, width, height, defects, rng=rng, bits=bits)


def motion_px_for(speed_m_s: float, exposure_s: float, gsd_m: float) -> float:
    """Motion blur length in pixels for a ground speed, exposure time and ground sampling."""
    return abs(speed_m_s) * exposure_s / gsd_m if gsd_m > 0 else math.inf
