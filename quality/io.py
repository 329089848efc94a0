"""Reading capture files (JPEG, PNG, TIFF incl. 16-bit) into frames `assess` accepts.

The only module of the package that touches the filesystem; used by the CLI and the
agent's directory camera source. Every failure is an `ImageReadError` naming the file and
saying what is wrong with it, in one line. A file is checked before a decoder sees it: at
most MAX_FILE_BYTES, one of the three formats by its magic bytes, and a header announcing at
most MAX_PIXELS pixels and MAX_FRAME_BYTES of decoded array (`headers`); OpenCV's own pixel
limit is set to the same. What the decoder prints is caught (`codec_log`): a message of
damaged data ("Corrupt JPEG data", a libpng error, ...) refuses the file, any other one is
kept in `Frame.warnings`; nothing reaches stderr.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from bounded import InputError, Limits, one_line, read_bytes
from quality.codec_log import codec_messages
from quality.frames import MAX_SIDE_PX, Kind
from quality.headers import HeaderError, read_header

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")
MAX_PIXELS = 50_000_000  # a 48 MP drone camera's frames fit
MAX_FRAME_BYTES = 160 * 2**20  # such a frame in 8-bit colour: 144 MB
MAX_FILE_BYTES = MAX_FRAME_BYTES
FILE_LIMITS = Limits(max_bytes=MAX_FILE_BYTES)
_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"
_DAMAGED = re.compile(
    r"corrupt|premature end|crc error|not enough image data|too much image data|"
    r"extra compressed data|truncat|invalid (code|distance|block|stored)|decompression error|"
    r"libpng error|bad huffman|data segment", re.IGNORECASE)
# OpenCV reads this once, at its first decode: set before any, it is the same bound.
os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(MAX_PIXELS))


class ImageReadError(ValueError):
    """A file that cannot be turned into a frame; the message names the file."""


@dataclass(frozen=True)
class Frame:
    """A decoded capture ready for `quality.assess`; `warnings`: what the decoder said."""

    pixels: NDArray[np.uint8 | np.uint16]
    kind: Kind
    path: str
    warnings: tuple[str, ...] = ()


def _refuse(name: str | Path, reason: str) -> ImageReadError:
    return ImageReadError(one_line(f"{name}: {reason}"))


def _check_header(name: str, data: bytes) -> None:
    try:
        header = read_header(data)
    except HeaderError as exc:
        raise _refuse(name, f"not a readable JPEG, PNG or TIFF image ({exc})") from None
    size = f"{header.width}×{header.height}"
    if header.width < 1 or header.height < 1:
        raise _refuse(name, f"{header.format} header announces {size} pixels")
    if max(header.width, header.height) > MAX_SIDE_PX or header.pixels > MAX_PIXELS:
        raise _refuse(name, f"{header.format} header announces {size} pixels, over the "
                            f"{MAX_PIXELS // 1_000_000} MP a capture may have")
    if header.decoded_bytes > MAX_FRAME_BYTES:
        raise _refuse(name, f"{header.format} header announces {size}×{header.channels} "
                            f"samples of {header.bytes_per_sample} bytes "
                            f"({header.decoded_bytes // 2**20} MiB decoded, over "
                            f"{MAX_FRAME_BYTES // 2**20} MiB)")


def _decode(name: str, data: bytes) -> tuple[NDArray[np.generic], tuple[str, ...]]:
    if not data:
        raise _refuse(name, "empty file")
    if len(data) > MAX_FILE_BYTES:
        raise _refuse(name, f"{len(data)} bytes, over the limit of {MAX_FILE_BYTES}")
    _check_header(name, data)
    if data[:2] == _JPEG_START and data[-2:] != _JPEG_END and _JPEG_END not in data[-64:]:
        raise _refuse(name, "truncated JPEG (no end-of-image marker)")
    with codec_messages() as messages:
        try:
            image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        except (cv2.error, MemoryError) as exc:
            image, failure = None, one_line(str(exc))[:120]
        else:
            failure = ""
    damaged = [m for m in messages if _DAMAGED.search(m)]
    if damaged:
        raise _refuse(name, f"damaged image data (decoder: {'; '.join(damaged)})")
    if image is None or image.size == 0:
        said = "; ".join(messages) or failure
        raise _refuse(name, "not a readable JPEG, PNG or TIFF image (corrupt or unsupported "
                            "format" + (f": {said})" if said else ")"))
    pixels = np.asarray(image)
    if max(pixels.shape[:2]) > MAX_SIDE_PX:
        raise _refuse(name, f"{pixels.shape[1]}×{pixels.shape[0]} is too large")
    return pixels, tuple(messages)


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
    try:
        data = read_bytes(p, FILE_LIMITS)
    except InputError as exc:
        raise _refuse(p, str(exc)) from None
    return decode_frame(data, kind, str(p))


def decode_frame(data: bytes, kind: Kind | Literal["auto"] = "auto",
                 name: str = "<image>") -> Frame:
    """Decode a capture held in memory, with every check of `read_frame` (`name` in errors)."""
    if kind not in ("auto", "rgb", "thermal"):
        raise ValueError(f"kind must be 'rgb', 'thermal' or 'auto', got {kind!r}")
    pixels, warnings = _decode(name, data)
    p = Path(name)
    chosen: Kind = detect_kind(pixels) if kind == "auto" else kind
    if chosen == "rgb":
        return Frame(_as_rgb(pixels, p), "rgb", name, warnings)
    return Frame(_as_thermal(pixels, p), "thermal", name, warnings)


def image_files(directory: str | os.PathLike[str]) -> list[Path]:
    """The capture files directly inside `directory`, sorted by name."""
    root = Path(directory)
    if not root.is_dir():
        raise ImageReadError(f"{root}: not a directory")
    return sorted(p for p in root.iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
