"""Per-thread scratch buffers, so scoring a frame does not allocate a dozen fresh arrays.

Each fresh multi-megabyte array is a new memory mapping whose pages fault in on first
touch; for a 640×512 thermal frame that costs more (≈ 3 ms) than the arithmetic
(≈ 1.8 ms). Buffers are reused per thread and per shape, so concurrent `assess`
calls in different threads never share one. Contents are valid until the same
thread asks for the same buffer again.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

MAX_BUFFERS = 32  # per thread: two frame sizes' worth of working images

_local = threading.local()


def buffer(name: str, shape: tuple[int, ...], dtype: DTypeLike = np.float32) -> NDArray[Any]:
    """An uninitialised array reused across calls from this thread."""
    cache: OrderedDict[tuple[str, tuple[int, ...], str], NDArray[Any]] | None = getattr(
        _local, "buffers", None)
    if cache is None:
        cache = OrderedDict()
        _local.buffers = cache
    key = (name, shape, np.dtype(dtype).str)
    found = cache.get(key)
    if found is None:
        found = np.empty(shape, dtype)
        cache[key] = found
        while len(cache) > MAX_BUFFERS:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return found
