"""The limits a reader enforces, and reading a file as text within them."""

from __future__ import annotations

import dataclasses
import os
import stat

from bounded.errors import InputError, clip


@dataclasses.dataclass(frozen=True, kw_only=True)
class Limits:
    """What one kind of input may hold; the defaults suit small hand-written files."""

    max_bytes: int
    max_depth: int = 32
    max_containers: int = 100_000
    max_values: int = 1_000_000
    max_number_chars: int = 40
    max_string_chars: int = 4096


def read_bytes(path: str | os.PathLike[str], limits: Limits) -> bytes:
    """The file's bytes; InputError if it is no regular file or larger than `max_bytes`.

    Never reads more than `max_bytes + 1` bytes, whatever the file claims or turns out to be.
    """
    if "\0" in os.fspath(path):
        raise InputError(f"cannot read {clip(os.fspath(path))}: the path holds a NUL byte")
    try:
        with open(path, "rb") as handle:
            info = os.fstat(handle.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise InputError("not a regular file")
            if info.st_size > limits.max_bytes:
                raise InputError(f"{info.st_size} bytes, over the limit of {limits.max_bytes}")
            data = handle.read(limits.max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}") from None
    if len(data) > limits.max_bytes:
        raise InputError(f"more than {limits.max_bytes} bytes")
    return data


def read_text(path: str | os.PathLike[str], limits: Limits, *,
              encoding: str = "utf-8") -> str:
    """The file's text; InputError if it is no regular file, too large or not `encoding`."""
    return decode_text(read_bytes(path, limits), encoding)


def decode_text(data: bytes, encoding: str = "utf-8") -> str:
    """`data` as text; InputError naming the line and the first byte that is not `encoding`."""
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(
            f"not {encoding.upper().removesuffix('-SIG')} text (byte {exc.start}: "
            f"{data[exc.start:exc.start + 4]!r})", f"line {line}") from None
