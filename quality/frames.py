"""Frame validation and reduction to the working resolution every measure runs at.

Scores are computed at a fixed working size (long side `RGB_WORKING_PX` for colour,
`THERMAL_WORKING_PX` for thermal; smaller frames at their own size), so a threshold
means the same on a 4000×3000 still and a 1000×750 one: blur is judged in pixels of the
working image, i.e. relative to the frame. The reduction averages pixels (area
interpolation), which also averages sensor noise down. Halving steps are used first: a
2× area reduction is a fast path in OpenCV (4000×3000 RGB → 1000×750 in ≈ 5 ms on one core,
against ≈ 14 ms for a direct 4× area resize).

Why 1000 px for RGB (`bench_quality`, 2000×1500 frames, sharp vs 6–12 px motion in
1000-px units, balanced accuracy at the best threshold / ms to reduce and measure):
long side 500: 0.75 / 2 ms; 750: 0.85 / 9; 1000: 0.95 / 6; 1500: 1.00 / 33;
2000: 1.00 / 28. Above 1000 px a 4000×3000 capture no longer fits the 30 ms budget;
below it small blur disappears in the reduction. Thermal cameras are 640 px wide or
less, so thermal frames are scored as they come.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.scratch import buffer

Kind = Literal["rgb", "thermal"]
KINDS: tuple[Kind, ...] = ("rgb", "thermal")

RGB_WORKING_PX = 1000
THERMAL_WORKING_PX = 640
MIN_SIDE_PX = 32
MAX_SIDE_PX = 20000

Grey = NDArray[np.float32]


@dataclass(frozen=True)
class Working:
    """A frame reduced to working size: what the measures consume.

    `grey` is float32 luminance in the frame's own units (8-bit levels or raw counts), a
    per-thread scratch buffer valid until this thread reduces its next frame;
    `colour` is the uint8 colour image (RGB only); `raw` is the reduced single-channel
    image in its original dtype (thermal only), for exact clipping counts.
    """

    kind: Kind
    grey: Grey
    full_scale: float
    colour: NDArray[np.uint8] | None
    raw: NDArray[np.uint8 | np.uint16] | None
    scale: float  # working pixels per original pixel (<= 1)


def check_frame(frame: object, kind: str) -> NDArray[np.uint8 | np.uint16]:
    """Return `frame` as a validated array for `kind`, or raise ValueError saying why not.

    rgb: H×W×3 uint8 (channel order does not matter: every measure is symmetric in the
    channels). thermal: H×W or H×W×1, uint8 or uint16 (raw radiometric counts).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be 'rgb' or 'thermal', got {kind!r}")
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array, got {type(frame).__name__}")
    if frame.size == 0:
        raise ValueError(f"frame is empty (shape {frame.shape})")
    if kind == "rgb":
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"rgb frame must be H×W×3, got shape {frame.shape}")
        if frame.dtype != np.uint8:
            raise ValueError(f"rgb frame must be uint8, got {frame.dtype}")
    else:
        if frame.ndim == 3 and frame.shape[2] == 1:
            frame = frame[:, :, 0]
        if frame.ndim != 2:
            raise ValueError(
                f"thermal frame must be single-channel H×W, got shape {frame.shape}"
                + (" (a colour or palette image? assess it as rgb)" if frame.ndim == 3 else "")
            )
        if frame.dtype not in (np.uint8, np.uint16):
            raise ValueError(f"thermal frame must be uint8 or uint16 counts, got {frame.dtype}")
    height, width = frame.shape[:2]
    if min(height, width) < MIN_SIDE_PX:
        raise ValueError(
            f"frame {width}×{height} is too small to judge: need at least "
            f"{MIN_SIDE_PX}×{MIN_SIDE_PX} pixels"
        )
    if max(height, width) > MAX_SIDE_PX:
        raise ValueError(f"frame {width}×{height} exceeds {MAX_SIDE_PX} pixels on a side")
    return frame


def reduce(image: NDArray[Any], long_side: int) -> NDArray[Any]:
    """Area-average `image` down so its long side is at most `long_side` pixels (into
    per-thread scratch buffers; `image` itself is returned if it is small enough)."""
    height, width = image.shape[:2]
    step = 0
    while max(height, width) >= 2 * long_side:
        height, width = height // 2, width // 2
        out = buffer(f"reduce{step}", (height, width, *image.shape[2:]), image.dtype)
        cv2.resize(image[: 2 * height, : 2 * width], (width, height), dst=out,
                   interpolation=cv2.INTER_AREA)
        image, step = out, step + 1
    if max(height, width) > long_side:
        f = long_side / max(height, width)
        size = (max(1, round(width * f)), max(1, round(height * f)))
        out = buffer("reduce_final", (size[1], size[0], *image.shape[2:]), image.dtype)
        cv2.resize(image, size, dst=out, interpolation=cv2.INTER_AREA)
        image = out
    return np.asarray(image)


def working(frame: NDArray[np.uint8 | np.uint16], kind: Kind,
            long_side: int | None = None) -> Working:
    """Reduce a validated frame to the working resolution of its kind."""
    width = frame.shape[1]
    if kind == "rgb":
        colour = np.asarray(reduce(np.ascontiguousarray(frame), long_side or RGB_WORKING_PX))
        grey = buffer("grey", colour.shape[:2])
        np.add(colour[:, :, 0], colour[:, :, 1], out=grey, dtype=np.float32)
        np.add(grey, colour[:, :, 2], out=grey)
        grey *= np.float32(1.0 / 3.0)  # the channel mean: the same in any channel order
        return Working("rgb", grey, 255.0, np.asarray(colour, np.uint8), None,
                       colour.shape[1] / width)
    raw = np.asarray(reduce(np.ascontiguousarray(frame), long_side or THERMAL_WORKING_PX))
    grey = buffer("grey", raw.shape)
    np.copyto(grey, raw, casting="unsafe")
    full = 255.0 if frame.dtype == np.uint8 else 65535.0
    return Working("thermal", grey, full, None, np.asarray(raw, frame.dtype),
                   raw.shape[1] / width)
