"""Reading capture files (JPEG, PNG, TIFF incl. 16-bit) into frames `assess` accepts.

The only module of the package that touches the filesystem; used by the CLI and the
agent's directory camera source. Every failure is an `ImageReadError` naming the file
and saying what is wrong with it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.frames import MAX_SIDE_PX, Kind

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")
MAX_FILE_BYTES = 512 * 1024 * 1024
_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"


class ImageReadError(ValueError):
    """A file that cannot be turned into a frame; the message names the file."""


@dataclass(frozen=True)
class Frame:
    """A decoded capture ready for `quality.assess`."""

    pixels: NDArray[np.uint8 | np.uint16]
    kind: Kind
    path: str


def _decode(path: Path) -> NDArray[np.generic]:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ImageReadError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if size == 0:
        raise ImageReadError(f"{path}: empty file")
    if size > MAX_FILE_BYTES:
        raise ImageReadError(f"{path}: {size} bytes is too large for a capture")
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise ImageReadError(f"{path}: cannot read ({exc.strerror or exc})") from None
    head = bytes(data[:2])
    if head == _JPEG_START and bytes(data[-2:]) != _JPEG_END and _JPEG_END not in bytes(data[-64:]):
        raise ImageReadError(f"{path}: truncated JPEG (no end-of-image marker)")
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise ImageReadError(f"{path}: not a readable JPEG, PNG or TIFF image "
                             "(corrupt or unsupported format)")
    pixels = np.asarray(image)
    if max(pixels.shape[:2]) > MAX_SIDE_PX:
        raise ImageReadError(f"{path}: {pixels.shape[1]}×{pixels.shape[0]} is too large")
    return pixels


def _single_channel(pixels: NDArray[np.generic]) -> NDArray[np.generic] | None:
    """The grey image if `pixels` is grey (2-D, H×W×1, or three equal channels)."""
    if pixels.ndim == 2:
        return pixels
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        return pixels[:, :, 0]
    if pixels.ndim == 3 and pixels.shape[2] in (3, 4):
        first = pixels[:, :, 0]
        if np.array_equal(first, pixels[:, :, 1]) and np.array_equal(first, pixels[:, :, 2]):
            return first
    return None


def detect_kind(pixels: NDArray[np.generic]) -> Kind:
    """'thermal' for single-channel (or grey stored as colour) images, else 'rgb'."""
    return "thermal" if _single_channel(pixels) is not None else "rgb"


def _as_rgb(pixels: NDArray[np.generic], path: Path) -> NDArray[np.uint8]:
    if pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        raise ImageReadError(f"{path}: a single-channel image is not an RGB capture "
                             "(check it with --kind thermal)")
    colour = pixels[:, :, :3]
    if colour.dtype == np.uint16:
        colour = np.right_shift(np.asarray(colour, np.uint16), 8).astype(np.uint8)
    if colour.dtype != np.uint8:
        raise ImageReadError(f"{path}: {colour.dtype} colour images are not supported")
    return np.ascontiguousarray(colour, dtype=np.uint8)


def _as_thermal(pixels: NDArray[np.generic], path: Path) -> NDArray[np.uint8 | np.uint16]:
    grey = _single_channel(pixels)
    if grey is None:
        raise ImageReadError(f"{path}: a colour image is not a radiometric thermal frame "
                             "(a palette-rendered preview? check it with --kind rgb)")
    if grey.dtype not in (np.uint8, np.uint16):
        raise ImageReadError(f"{path}: {grey.dtype} thermal images are not supported "
                             "(need 8- or 16-bit counts)")
    return np.ascontiguousarray(grey)


def read_frame(path: str | os.PathLike[str], kind: Kind | Literal["auto"] = "auto") -> Frame:
    """Decode one capture file; `kind='auto'` picks thermal for grey images, else rgb.

    Colour comes back in the file's channel order as OpenCV decodes it (BGR), which the
    quality measures do not care about. Raises ImageReadError.
    """
    p = Path(path)
    pixels = _decode(p)
    chosen: Kind = detect_kind(pixels) if kind == "auto" else kind
    if chosen == "rgb":
        return Frame(_as_rgb(pixels, p), "rgb", str(p))
    if chosen == "thermal":
        return Frame(_as_thermal(pixels, p), "thermal", str(p))
    raise ValueError(f"kind must be 'rgb', 'thermal' or 'auto', got {kind!r}")


def image_files(directory: str | os.PathLike[str]) -> list[Path]:
    """The capture files directly inside `directory`, sorted by name."""
    root = Path(directory)
    if not root.is_dir():
        raise ImageReadError(f"{root}: not a directory")
    return sorted(p for p in root.iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
