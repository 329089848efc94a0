"""Shared frames for the quality tests: the real PV captures and small generated ones."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from quality.synth import optics

PV_IMAGES = Path(os.environ.get(
    "PVSWARM_PV_IMAGES",
    Path(__file__).resolve().parents[2] / "data" / "pv-images",
))

REAL_RGB = PV_IMAGES / "rgb" / "quadcropper_rgb_000000.jpg"
REAL_THERMAL_RAW = (
    PV_IMAGES / "thermal" / "quadcropper_ir_000000.tiff",
    PV_IMAGES / "thermal" / "rentadrone_DJI_20220902151742_0028_T_raw16_DERIVED.tiff",
)
REAL_THERMAL_PREVIEW = PV_IMAGES / "thermal" / "rentadrone_DJI_20220902151742_0028_T.JPG"


def _read(path: Path) -> NDArray[np.generic]:
    assert path.is_file(), f"real PV frame missing: {path}"
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image is not None, path
    return np.asarray(image)


@pytest.fixture(scope="session")
def real_rgb() -> NDArray[np.uint8]:
    return np.asarray(_read(REAL_RGB), np.uint8)


@pytest.fixture(scope="session")
def real_thermal_raw() -> list[NDArray[np.uint16]]:
    return [np.asarray(_read(p), np.uint16) for p in REAL_THERMAL_RAW]


def blur_rgb(frame: NDArray[np.uint8], *, motion: float = 0.0, angle: float = 0.0,
             defocus: float = 0.0) -> NDArray[np.uint8]:
    """A real colour frame blurred in linear light, as the lens would have."""
    linear = optics.srgb_decode(frame)
    linear = optics.defocus(optics.motion_blur(linear, motion, angle), defocus)
    return optics.srgb_encode(linear)


def glare_rgb(frame: NDArray[np.uint8], x: float, y: float, radius: float,
              intensity: float) -> NDArray[np.uint8]:
    linear = optics.add_glare(optics.srgb_decode(frame), x, y, radius, intensity)
    return optics.srgb_encode(linear)


def blur_counts(frame: NDArray[np.uint16], *, motion: float = 0.0, angle: float = 0.0,
                defocus: float = 0.0) -> NDArray[np.uint16]:
    """A real thermal frame blurred in counts (radiance is linear in counts)."""
    smeared = optics.defocus(optics.motion_blur(frame.astype(np.float32), motion, angle),
                             defocus)
    return np.clip(np.rint(smeared), 0, 65535).astype(np.uint16)
