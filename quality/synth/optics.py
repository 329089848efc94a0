"""Optical and sensor degradations on linear float32 images (H×W or H×W×3).

Shared by the synthetic renderer and by tests that degrade real frames, so a defect
looks the same whether it is rendered or applied to a recorded capture.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

FloatImage = NDArray[np.float32]

_SUBSAMPLES = 8


def _filter(image: FloatImage, kernel: FloatImage) -> FloatImage:
    out = cv2.filter2D(image, cv2.CV_32F, kernel, borderType=cv2.BORDER_REFLECT)
    return np.asarray(out, dtype=np.float32)


def motion_kernel(length: float, angle_deg: float) -> FloatImage:
    """A normalised line kernel `length` pixels long at `angle_deg` (0 = along x)."""
    if length <= 1.0:
        return np.ones((1, 1), np.float32)
    half = math.ceil(length / 2.0) + 1
    size = 2 * half + 1
    kernel = np.zeros((size, size), np.float32)
    dx, dy = math.cos(math.radians(angle_deg)), -math.sin(math.radians(angle_deg))
    steps = max(2, math.ceil(length * _SUBSAMPLES))
    t = (np.arange(steps, dtype=np.float64) + 0.5) / steps - 0.5
    xs, ys = half + t * length * dx, half + t * length * dy
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    fx, fy = xs - x0, ys - y0
    for ox, oy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                      (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(kernel, (y0 + oy, x0 + ox), w.astype(np.float32))
    return np.asarray(kernel / kernel.sum(), np.float32)


def disk_kernel(radius: float) -> FloatImage:
    """A normalised, anti-aliased pillbox of `radius` pixels (the defocus point spread)."""
    if radius <= 0.5:
        return np.ones((1, 1), np.float32)
    half = math.ceil(radius) + 1
    fine = (np.arange((2 * half + 1) * _SUBSAMPLES) + 0.5) / _SUBSAMPLES - half - 0.5
    inside = (fine[None, :] ** 2 + fine[:, None] ** 2 <= radius**2).astype(np.float32)
    size = 2 * half + 1
    kernel = inside.reshape(size, _SUBSAMPLES, size, _SUBSAMPLES).mean(axis=(1, 3))
    return np.asarray(kernel / kernel.sum(), np.float32)


def motion_blur(image: FloatImage, length: float, angle_deg: float = 0.0) -> FloatImage:
    """Linear motion blur: the camera moved `length` pixels at `angle_deg` while exposing."""
    if length <= 1.0:
        return image
    return _filter(image, motion_kernel(length, angle_deg))


def defocus(image: FloatImage, radius: float) -> FloatImage:
    """Defocus blur: convolution with a pillbox of `radius` pixels."""
    if radius <= 0.5:
        return image
    return _filter(image, disk_kernel(radius))


def gaussian(image: FloatImage, sigma: float) -> FloatImage:
    """The lens and sensor's own point spread, modelled as a Gaussian of `sigma` pixels."""
    if sigma <= 0.0:
        return image
    out = cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    return np.asarray(out, dtype=np.float32)


def glare_map(height: int, width: int, *, x: float, y: float, radius: float,
              intensity: float) -> FloatImage:
    """Radiance of a specular sun reflection: a bright core and a wide, dimmer bloom.

    `x`, `y` are the centre as fractions of the frame, `radius` the core's Gaussian sigma
    as a fraction of the frame's long side, `intensity` the peak in units of white (values
    above 1 saturate a normally exposed sensor).
    """
    sigma = max(radius * max(height, width), 0.5)
    cx, cy = x * (width - 1), y * (height - 1)
    gx = np.exp(-0.5 * ((np.arange(width, dtype=np.float32) - cx) / sigma) ** 2)
    gy = np.exp(-0.5 * ((np.arange(height, dtype=np.float32) - cy) / sigma) ** 2)
    core = np.multiply.outer(gy, gx)
    bloom = np.power(core, 1.0 / 9.0)  # the same Gaussian, three times wider
    return np.asarray(intensity * (0.8 * core + 0.2 * bloom), np.float32)


def add_glare(image: FloatImage, x: float, y: float, radius: float,
              intensity: float) -> FloatImage:
    """`image` with a specular reflection added to every channel (the sun is white)."""
    spot = glare_map(image.shape[0], image.shape[1], x=x, y=y, radius=radius,
                     intensity=intensity)
    if image.ndim == 3:
        spot = spot[:, :, None]
    return np.asarray(image + spot, dtype=np.float32)


def luminance_noise(shape: tuple[int, ...], sigma: float,
                    rng: np.random.Generator) -> FloatImage:
    """Zero-mean uniform noise of standard deviation `sigma` over an H×W grid."""
    noise = rng.random(shape[:2], dtype=np.float32)
    noise -= np.float32(0.5)
    noise *= np.float32(sigma * math.sqrt(12.0))
    return noise


def add_noise(image: FloatImage, sigma: float, rng: np.random.Generator) -> FloatImage:
    """Zero-mean sensor noise of standard deviation `sigma`.

    Uniform-distributed (cheap to draw) and, on colour images, the same in every channel:
    luminance noise, which is what survives a camera's demosaicing and denoising.
    """
    if sigma <= 0.0:
        return image
    noise = luminance_noise(image.shape, sigma, rng)
    if image.ndim == 3:
        noise = noise[:, :, None]
    return np.asarray(image + noise, dtype=np.float32)


_ENCODE_STEPS = 65535  # linear values are quantised to 16 bits before the gamma table
_ENCODE_TABLE = np.asarray(np.clip(np.rint(
    (np.arange(_ENCODE_STEPS + 1, dtype=np.float64) / _ENCODE_STEPS) ** (1.0 / 2.2) * 255.0),
    0, 255), np.uint8)


_ENCODE_BAND_ROWS = 64  # bands small enough that the temporaries stay in cache


def srgb_encode(linear: FloatImage | list[FloatImage], gain: float = 1.0,
                noise_sigma: float = 0.0, rng: np.random.Generator | None = None,
                ) -> NDArray[np.uint8]:
    """Linear radiance (H×W, H×W×3, or a list of H×W planes) times `gain`, plus luminance
    noise of `noise_sigma` after the gain (the same in every channel, drawn from `rng` as
    `luminance_noise` would over the whole frame), to 8-bit display values (gamma 2.2),
    clipping out of [0, 1] as a sensor does. A 16-bit lookup table applied band by band:
    several times faster than a power function over whole interleaved frames."""
    if isinstance(linear, np.ndarray):
        planes = list(cv2.split(linear)) if linear.ndim == 3 else [linear]
    else:
        planes = list(linear)
    planes = [np.ascontiguousarray(p, np.float32) for p in planes]
    height, width = planes[0].shape
    if noise_sigma > 0.0 and rng is None:
        raise ValueError("srgb_encode: noise needs a random generator")
    outs = [np.empty((height, width), np.uint8) for _ in planes]
    for top in range(0, height, _ENCODE_BAND_ROWS):
        rows = slice(top, min(top + _ENCODE_BAND_ROWS, height))
        noise = None
        if noise_sigma > 0.0 and rng is not None:
            # added before the gain at 1/gain: the same as after it
            noise = luminance_noise((rows.stop - top, width), noise_sigma / gain, rng)
        for plane, out in zip(planes, outs, strict=True):
            band = plane[rows] if noise is None else cv2.add(plane[rows], noise)
            index = np.asarray(cv2.multiply(band, _ENCODE_STEPS * gain, dtype=cv2.CV_16U),
                               np.uint16)
            np.take(_ENCODE_TABLE, index, out=out[rows], mode="clip")
    if isinstance(linear, np.ndarray) and linear.ndim == 2:
        return outs[0]
    return np.asarray(cv2.merge(outs), np.uint8)


def srgb_decode(frame: NDArray[np.uint8]) -> FloatImage:
    """8-bit display values to linear [0, 1] radiance (inverse of `srgb_encode`)."""
    table = ((np.arange(256, dtype=np.float32) / 255.0) ** 2.2).astype(np.float32)
    return table[frame]
