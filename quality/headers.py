"""What a JPEG, PNG or TIFF file says it holds, read from its header alone (sans-IO).

A decoder allocates what the header announces: a 1 KB file can claim 65535×65535 pixels.
`read_header(data)` finds the format by its magic bytes and returns the announced size,
samples per pixel and bytes per sample, so the caller can refuse a frame before a decoder
sees it. The estimate is what the decoded array takes at most (a palette PNG counts three
channels, an alpha one four). Anything that is not one of the three formats, or whose header
cannot be read, raises HeaderError.
"""

from __future__ import annotations

import dataclasses
import struct

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8"
TIFF_MAGICS = (b"II*\x00", b"MM\x00*")
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 4, 6: 4}  # colour type -> channels once decoded
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # not DHT, JPG, DAC
_JPEG_STANDALONE = frozenset({0x01, *range(0xD0, 0xD8)})  # TEM, RSTn: no length
_TIFF_WIDTH, _TIFF_HEIGHT, _TIFF_BITS, _TIFF_SAMPLES = 256, 257, 258, 277
_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4)}  # SHORT, LONG
_MAX_TIFF_ENTRIES = 4096


class HeaderError(ValueError):
    """The data is not a JPEG, PNG or TIFF whose size can be read."""


@dataclasses.dataclass(frozen=True)
class ImageHeader:
    format: str
    width: int
    height: int
    channels: int
    bytes_per_sample: int

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def decoded_bytes(self) -> int:
        """The most the decoded array takes."""
        return self.pixels * self.channels * self.bytes_per_sample


def read_header(data: bytes) -> ImageHeader:
    if data.startswith(PNG_MAGIC):
        reader = _png
    elif data.startswith(JPEG_MAGIC):
        reader = _jpeg
    elif data[:4] in TIFF_MAGICS:
        reader = _tiff
    else:
        raise HeaderError("not a JPEG, PNG or TIFF file")
    try:
        return reader(data)
    except (struct.error, IndexError) as exc:  # a field cut short: the parsers index freely
        raise HeaderError(f"header cut short ({exc})") from None


def _png(data: bytes) -> ImageHeader:
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise HeaderError("PNG without its IHDR header")
    width, height, depth, colour = struct.unpack(">IIBB", data[16:26])
    if colour not in _PNG_CHANNELS or depth not in (1, 2, 4, 8, 16):
        raise HeaderError(f"PNG colour type {colour} with bit depth {depth} is not valid")
    return ImageHeader("PNG", width, height, _PNG_CHANNELS[colour], 2 if depth == 16 else 1)


def _jpeg(data: bytes) -> ImageHeader:
    """The first frame header (SOFn) before the scan data; markers are walked by length."""
    offset = 2
    while offset + 4 <= len(data):
        if data[offset] != 0xFF:
            raise HeaderError(f"JPEG marker expected at byte {offset}")
        marker = data[offset + 1]
        if marker == 0xFF:  # fill byte
            offset += 1
            continue
        if marker in _JPEG_STANDALONE:
            offset += 2
            continue
        if marker in (0xD9, 0xDA):  # EOI or SOS before any frame header
            break
        (length,) = struct.unpack(">H", data[offset + 2:offset + 4])
        if length < 2:
            raise HeaderError(f"JPEG segment of length {length} at byte {offset}")
        if marker in _JPEG_SOF:
            if offset + 10 > len(data):
                break
            precision, height, width, components = struct.unpack(
                ">BHHB", data[offset + 4:offset + 10])
            if components not in (1, 3, 4) or precision not in (8, 12, 16):
                raise HeaderError(f"JPEG with {components} components of {precision} bits")
            return ImageHeader("JPEG", width, height, max(components, 3) if components > 1
                               else 1, 1 if precision == 8 else 2)
        offset += 2 + length
    raise HeaderError("JPEG without a frame header before its image data")


def _tiff(data: bytes) -> ImageHeader:
    """Width, height, bits and samples from the first image directory (IFD)."""
    order = "<" if data[:2] == b"II" else ">"
    if len(data) < 8:
        raise HeaderError("TIFF header cut short")
    (ifd,) = struct.unpack(order + "I", data[4:8])
    if ifd < 8 or ifd + 2 > len(data):
        raise HeaderError("TIFF image directory outside the file")
    (count,) = struct.unpack(order + "H", data[ifd:ifd + 2])
    if count > _MAX_TIFF_ENTRIES or ifd + 2 + 12 * count > len(data):
        raise HeaderError(f"TIFF image directory of {count} entries does not fit the file")
    tags: dict[int, tuple[int, ...]] = {}
    for n in range(count):
        entry = data[ifd + 2 + 12 * n: ifd + 14 + 12 * n]
        tag, kind, values = struct.unpack(order + "HHI", entry[:8])
        if tag in (_TIFF_WIDTH, _TIFF_HEIGHT, _TIFF_BITS, _TIFF_SAMPLES) and kind in _TIFF_TYPES:
            tags[tag] = _tiff_values(data, order, kind, values, entry[8:12])
    if not tags.get(_TIFF_WIDTH) or not tags.get(_TIFF_HEIGHT):
        raise HeaderError("TIFF without ImageWidth and ImageLength")
    samples = (tags.get(_TIFF_SAMPLES) or (1,))[0]
    bits = max(tags.get(_TIFF_BITS) or (1,))
    if not 1 <= samples <= 16 or not 1 <= bits <= 64:
        raise HeaderError(f"TIFF with {samples} samples of {bits} bits")
    return ImageHeader("TIFF", tags[_TIFF_WIDTH][0], tags[_TIFF_HEIGHT][0], samples,
                       max(1, (bits + 7) // 8))


def _tiff_values(data: bytes, order: str, kind: int, count: int,
                 inline: bytes) -> tuple[int, ...]:
    code, size = _TIFF_TYPES[kind]
    count = min(count, 16)
    if count * size <= 4:
        return struct.unpack(order + code * count, inline[: count * size])
    (where,) = struct.unpack(order + "I", inline)
    if where + count * size > len(data):
        raise HeaderError("TIFF tag values outside the file")
    return struct.unpack(order + code * count, data[where:where + count * size])
