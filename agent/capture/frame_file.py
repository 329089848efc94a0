"""Frames as files analysis tools take as they are: RGB (and 8-bit grey) as JPEG at quality
92 with 4:4:4 chroma, 16-bit thermal as an uncompressed single-channel TIFF holding the
camera's radiometric values unchanged, each with its EXIF and XMP (`agent.capture.geotag`).

`write_frame` is the one call of the capture path: frame array + sidecar meta in, the file
out. It blocks (encoding, disk), so it runs in the capture executor, never on the event
loop. Meta that is not a valid sidecar still gets its frame written, untagged, with a
warning: a capture is never lost to its metadata.

`write_original` keeps a camera's own file instead (never re-encoded): a JPEG gains only
what it lacks, our EXIF when it has none and the drone-dji XMP when it has no XMP
(`agent.capture.jpeg_segments`: every byte the camera wrote stays); a JPEG whose EXIF has
no GPS, and any other format, are kept exactly as written, the pose in the sidecar (and the
report's `geo.txt`).
"""

from __future__ import annotations

import io
import os
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import structlog
from numpy.typing import NDArray
from PIL import ExifTags, Image, TiffImagePlugin

from agent.capture.geotag import FrameTags, frame_tags
from agent.capture.jpeg_segments import EXIF_HEADER, XMP_HEADER, add_segments, leading_segments
from agent.capture.sidecar import Sidecar, SidecarError, parse_sidecar

log = structlog.get_logger(__name__)

JPEG_QUALITY = 92
"""Photogrammetry wants ≥ 90: fine texture survives for feature matching."""
JPEG_FULL_CHROMA = 0
"""Pillow's subsampling 0 is 4:4:4 (no chroma subsampling)."""
XMP_TAG = 700
RGB_CHANNELS = 3
JPEG_SUFFIX, TIFF_SUFFIX, PNG_SUFFIX = ".jpg", ".tiff", ".png"
JPEG_SUFFIXES = (".jpg", ".jpeg")


@dataclass(frozen=True)
class EncodedFrame:
    data: bytes
    suffix: str
    tagged: bool


def _exif(tags: FrameTags) -> Image.Exif:
    exif = Image.Exif()
    exif.update(tags.ifd0)
    exif.get_ifd(ExifTags.IFD.Exif).update(tags.exif)
    exif.get_ifd(ExifTags.IFD.GPSInfo).update(tags.gps)
    return exif


def _jpeg(pixels: NDArray[np.uint8], tags: FrameTags | None) -> bytes:
    image = Image.fromarray(pixels)
    out = io.BytesIO()
    if tags is None:
        image.save(out, "JPEG", quality=JPEG_QUALITY, subsampling=JPEG_FULL_CHROMA)
        return out.getvalue()
    image.save(out, "JPEG", quality=JPEG_QUALITY, subsampling=JPEG_FULL_CHROMA,
               exif=_exif(tags), xmp=tags.xmp)
    return out.getvalue()


def _tiff16(pixels: NDArray[np.uint16], tags: FrameTags | None) -> bytes:
    image = Image.fromarray(np.ascontiguousarray(pixels))
    info = TiffImagePlugin.ImageFileDirectory_v2()
    if tags is not None:
        for tag, value in tags.ifd0.items():
            info[tag] = value
        info[ExifTags.IFD.Exif] = dict(tags.exif)
        info[ExifTags.IFD.GPSInfo] = dict(tags.gps)
        info[XMP_TAG] = tags.xmp
    out = io.BytesIO()
    image.save(out, "TIFF", tiffinfo=info)
    return out.getvalue()


def _png(pixels: NDArray[Any]) -> bytes:
    import cv2

    image = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR) if pixels.ndim == RGB_CHANNELS else pixels
    ok, data = cv2.imencode(PNG_SUFFIX, image)
    if not ok:
        raise OSError("the frame could not be encoded as PNG")
    return bytes(data.tobytes())


def encode_frame(frame: NDArray[Any], sidecar: Sidecar | None) -> EncodedFrame:
    """The frame's file bytes: JPEG for 8-bit RGB or grey, 16-bit TIFF for single-channel
    uint16 (thermal), tagged from `sidecar` when given. Any other layout (16-bit colour) is
    kept losslessly as an untagged PNG."""
    height, width = frame.shape[:2]
    tags = frame_tags(sidecar, width, height) if sidecar is not None else None
    rgb = frame.ndim == RGB_CHANNELS and frame.shape[2] == RGB_CHANNELS
    if frame.dtype == np.uint8 and (frame.ndim == 2 or rgb):
        return EncodedFrame(_jpeg(frame, tags), JPEG_SUFFIX, tags is not None)
    if frame.dtype == np.uint16 and frame.ndim == 2:
        return EncodedFrame(_tiff16(frame, tags), TIFF_SUFFIX, tags is not None)
    return EncodedFrame(_png(frame), PNG_SUFFIX, False)


def _sidecar(capture_id: str, meta: Mapping[str, Any]) -> Sidecar | None:
    try:
        return parse_sidecar(meta)
    except SidecarError as exc:
        log.warning("frame_not_geotagged", capture_id=capture_id, drone_id=meta.get("drone_id"),
                    reason=str(exc))
        return None


def _write_atomic(path: Path, data: bytes) -> Path:
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_frame(folder: Path, capture_id: str, frame: NDArray[Any],
                meta: Mapping[str, Any]) -> Path:
    """Write `<folder>/<capture_id>.<jpg|tiff>` tagged from the sidecar `meta`, atomically;
    returns its path. OSError when the disk refuses."""
    sidecar = _sidecar(capture_id, meta)
    encoded = encode_frame(frame, sidecar)
    if sidecar is not None and not encoded.tagged:
        log.warning("frame_not_geotagged", capture_id=capture_id, drone_id=sidecar.drone_id,
                    reason=f"a {frame.dtype} frame of shape {frame.shape} is kept as PNG")
    return _write_atomic(folder / f"{capture_id}{encoded.suffix}", encoded.data)


def exif_bytes(tags: FrameTags) -> bytes:
    """The EXIF block of `tags` as an APP1 payload (its "Exif" header included)."""
    data: bytes = _exif(tags).tobytes()
    return data if data.startswith(EXIF_HEADER) else EXIF_HEADER + data


def original_with_tags(data: bytes, tags: FrameTags) -> tuple[bytes, list[str]]:
    """A camera's JPEG with what it lacks added (EXIF when it has none, XMP when it has
    none), and which; ValueError when the bytes are not a JPEG."""
    leading = leading_segments(data)
    payloads, added = [], []
    if not leading.has_exif:
        payloads.append(exif_bytes(tags))
        added.append("exif")
    if not leading.has_xmp:
        payloads.append(XMP_HEADER + tags.xmp)
        added.append("xmp")
    return (add_segments(data, payloads) if payloads else data), added


def write_original(folder: Path, capture_id: str, original: Path, shape: tuple[int, ...],
                   meta: Mapping[str, Any]) -> Path:
    """Keep the camera's file `original` (of pixel array `shape`) as
    `<folder>/<capture_id><its suffix>`, atomically, a JPEG with the tags it lacks (see the
    module docstring). OSError when it cannot be read or written."""
    data = original.read_bytes()
    suffix = original.suffix.lower()
    sidecar = _sidecar(capture_id, meta)
    added: list[str] = []
    if sidecar is not None and suffix in JPEG_SUFFIXES:
        try:
            data, added = original_with_tags(data, frame_tags(sidecar, shape[1], shape[0]))
        except ValueError as exc:
            log.warning("original_kept_untagged", capture_id=capture_id,
                        drone_id=sidecar.drone_id, reason=str(exc))
    log.info("original_kept", capture_id=capture_id, drone_id=meta.get("drone_id"),
             file=original.name, tags_added=added)
    return _write_atomic(folder / f"{capture_id}{suffix}", data)
