"""The packing boundary: every outgoing message becomes bytes here, whatever its values.

A MAVLink field has a wire type (int32, uint16, ...). A value that does not fit (a home
altitude of 1e10 m is 1e13 mm, past int32) must not stop a stream: `pack` packs the message
as built, and only when that fails fits each integer field into its type (rounded, clamped
to the type's range, NaN/inf as 0) and packs again. Values are kept in range upstream (the
command and parameter bounds); this is the last line, so the loop never breaks on a value.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from mavlink_sim.dialect import MAVLinkMessage, mavlink

INT_RANGES: dict[str, tuple[int, int]] = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
PACK_ERRORS = (struct.error, OverflowError, ValueError, TypeError)


class PackStats:
    """How many messages needed fitting, and how many could not be sent at all, by type."""

    def __init__(self) -> None:
        self.fitted: dict[str, int] = {}
        self.dropped: dict[str, int] = {}


def fit_int(value: Any, ctype: str) -> int:
    """`value` as an integer of C type `ctype`: rounded and clamped; non-finite is 0."""
    low, high = INT_RANGES[ctype]
    if isinstance(value, bool) or not isinstance(value, int):
        number = float(value)
        if not math.isfinite(number):
            return 0
        value = round(number)
    return low if value < low else high if value > high else value


def fit(msg: MAVLinkMessage) -> MAVLinkMessage:
    """A copy of `msg` whose integer fields all fit their wire types."""
    values: list[Any] = []
    lengths = dict(zip(msg.ordered_fieldnames, msg.array_lengths, strict=True))  # wire order
    for name, ctype in zip(msg.fieldnames, msg.fieldtypes, strict=True):  # declared order
        value, length = getattr(msg, name), lengths[name]
        if ctype in INT_RANGES:
            if length:
                items = list(value)[:length]
                value = [fit_int(v, ctype) for v in items] + [0] * (length - len(items))
            else:
                value = fit_int(value, ctype)
        elif ctype == "char" and isinstance(value, str | bytes):
            raw = value.encode() if isinstance(value, str) else value
            value = raw[:length] if length else raw[:1]
        values.append(value)
    return type(msg)(*values)


def pack(msg: MAVLinkMessage, mav: mavlink.MAVLink, stats: PackStats) -> bytes | None:
    """The frame for `msg`, fitting its fields if they do not pack; None if nothing helps."""
    kind = msg.get_type()
    try:
        return bytes(msg.pack(mav))
    except PACK_ERRORS:
        pass
    try:
        frame = bytes(fit(msg).pack(mav))
    except PACK_ERRORS:
        stats.dropped[kind] = stats.dropped.get(kind, 0) + 1
        return None
    stats.fitted[kind] = stats.fitted.get(kind, 0) + 1
    return frame
