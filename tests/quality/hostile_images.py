"""Hostile image files made in code: header bombs, damaged JPEGs, and a seeded mutator.

Used by the image tests and by the fuzz run (`python -m tests.quality.fuzz_images`), which
decodes thousands of mutated files in its own process so its peak memory can be measured.
"""

from __future__ import annotations

import random
import struct
import zlib

import cv2
import numpy as np

from quality.synth import render

SEED_SIZE = (64, 48)


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(
        ">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def png_claiming(width: int, height: int, rows: int = 4, colour: int = 2) -> bytes:
    """A valid-looking PNG announcing width×height, with real compressed data for `rows`."""
    channels = {0: 1, 2: 3, 6: 4}[colour]
    raw = b"".join(b"\x00" + bytes(width * channels) for _ in range(rows))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, colour, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr)
            + _chunk(b"IDAT", zlib.compress(raw, 9)) + _chunk(b"IEND", b""))


def jpeg_claiming(width: int, height: int) -> bytes:
    """A small real JPEG whose frame header is rewritten to announce width×height."""
    data = bytearray(seed_images()["rgb.jpg"])
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def tiff_claiming(width: int, height: int, samples: int = 3, bits: int = 8) -> bytes:
    """A minimal little-endian TIFF announcing width×height, with one tiny strip."""
    entries = [(256, 4, 1, width), (257, 4, 1, height), (258, 3, 1, bits),
               (259, 3, 1, 1), (262, 3, 1, 2), (273, 4, 1, 8 + 2 + 12 * 9 + 4),
               (277, 3, 1, samples), (278, 4, 1, height), (279, 4, 1, 16)]
    ifd = struct.pack("<H", len(entries)) + b"".join(
        struct.pack("<HHII", tag, kind, count, value) for tag, kind, count, value in entries)
    return b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0) + bytes(16)


def damaged_jpegs(count: int, seed: int = 0) -> list[bytes]:
    """JPEGs of a real-looking frame with a few bits flipped in their entropy-coded data."""
    data = encode(render("rgb", 640, 512, seed=3), ".jpg")
    scan = data.index(b"\xff\xda") + 20
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        flipped = bytearray(data)
        for _ in range(3):
            at = rng.randrange(scan, len(data) - 2)
            flipped[at] ^= 1 << rng.randrange(8)
        out.append(bytes(flipped))
    return out


def encode(pixels: object, suffix: str) -> bytes:
    ok, buf = cv2.imencode(suffix, np.asarray(pixels))
    assert ok
    return buf.tobytes()


def seed_images() -> dict[str, bytes]:
    """Small valid captures of every kind the reader takes: the fuzz's starting points."""
    width, height = SEED_SIZE
    colour = np.asarray(render("rgb", width, height, seed=1), np.uint8)
    counts = np.asarray(render("thermal", width, height, seed=1), np.uint16)
    return {
        "rgb.jpg": encode(colour, ".jpg"),
        "grey.jpg": encode((counts >> 8).astype(np.uint8), ".jpg"),
        "rgb.png": encode(colour, ".png"),
        "counts.png": encode(counts, ".png"),
        "counts.tif": encode(counts, ".tif"),
        "rgb.tif": encode(colour, ".tif"),
    }


_SIZES = (0, 1, 31, 32, 640, 4096, 7000, 20001, 65535, 2**31 - 1, 2**32 - 1)


def mutate(rng: random.Random, data: bytes) -> bytes:
    """One to four random changes: bit flips, bytes set, cuts, splices, announced sizes."""
    out = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        choice = rng.random()
        at = rng.randrange(len(out)) if out else 0
        if choice < 0.35 and out:
            out[at] ^= 1 << rng.randrange(8)
        elif choice < 0.5 and out:
            out[at] = rng.choice((0x00, 0xFF, 0xD8, 0xD9, 0xDA, 0xC0))
        elif choice < 0.6:
            del out[rng.randrange(len(out) + 1):]
        elif choice < 0.7 and out:
            end = min(len(out), at + rng.randint(1, 64))
            out[at:at] = out[at:end]
        elif choice < 0.8:
            out[at:at] = rng.randbytes(rng.randint(1, 16))
        else:
            _announce(rng, out)
    return bytes(out)


def _announce(rng: random.Random, out: bytearray) -> None:
    """Rewrite the size a header announces, where the format keeps it."""
    size = rng.choice(_SIZES)
    if out[:8] == b"\x89PNG\r\n\x1a\n" and len(out) >= 24:
        field = rng.choice((16, 20))
        out[field:field + 4] = struct.pack(">I", size)
    elif out[:2] == b"\xff\xd8" and b"\xff\xc0" in out:
        sof = out.index(b"\xff\xc0") + 5 + 2 * rng.randrange(2)
        out[sof:sof + 2] = struct.pack(">H", size & 0xFFFF)
    elif out[:4] == b"II*\x00" and len(out) > 64:
        at = rng.randrange(8, len(out) - 4)
        out[at:at + 4] = struct.pack("<I", size)
