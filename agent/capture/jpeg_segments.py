"""Adding metadata to a camera's own JPEG without touching anything the camera wrote
(sans-IO: bytes in, bytes out).

A JPEG is a start marker, then segments: the application segments (APP0 JFIF, APP1 Exif,
APP1 XMP, ...) come first, then the tables and the entropy-coded image. `add_segments`
inserts new APP1 segments after the leading application segments and copies every other
byte as it was, so the image is not re-encoded and the camera's own EXIF and XMP stay
exactly as written.
"""

from __future__ import annotations

from dataclasses import dataclass

SOI = b"\xff\xd8"
APP1 = 0xE1
APP_FIRST, APP_LAST, COMMENT = 0xE0, 0xEF, 0xFE
EXIF_HEADER = b"Exif\x00\x00"
XMP_HEADER = b"http://ns.adobe.com/xap/1.0/\x00"
MAX_SEGMENT_PAYLOAD = 0xFFFF - 2


@dataclass(frozen=True)
class Leading:
    """What the JPEG's leading application segments hold, and where they end."""

    end: int
    has_exif: bool
    has_xmp: bool


def leading_segments(data: bytes) -> Leading:
    """The JPEG's leading application and comment segments; ValueError if not a JPEG."""
    if not data.startswith(SOI):
        raise ValueError("not a JPEG (no start-of-image marker)")
    i, has_exif, has_xmp = len(SOI), False, False
    while i + 4 <= len(data) and data[i] == 0xFF:
        marker = data[i + 1]
        if not (APP_FIRST <= marker <= APP_LAST or marker == COMMENT):
            break
        length = int.from_bytes(data[i + 2:i + 4], "big")
        if length < 2 or i + 2 + length > len(data):
            raise ValueError(f"a JPEG segment at byte {i} runs past the end of the file")
        payload = data[i + 4:i + 2 + length]
        if marker == APP1:
            has_exif = has_exif or payload.startswith(EXIF_HEADER)
            has_xmp = has_xmp or payload.startswith(XMP_HEADER)
        i += 2 + length
    return Leading(i, has_exif, has_xmp)


def app1(payload: bytes) -> bytes:
    """One APP1 segment; ValueError when the payload is too long for one."""
    if len(payload) > MAX_SEGMENT_PAYLOAD:
        raise ValueError(f"an APP1 payload of {len(payload)} bytes does not fit a segment")
    return b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload


def add_segments(data: bytes, payloads: list[bytes]) -> bytes:
    """`data` with an APP1 segment per payload after its leading application segments."""
    end = leading_segments(data).end
    return data[:end] + b"".join(app1(p) for p in payloads) + data[end:]
