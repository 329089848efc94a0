"""The direction rule written out item by item in plain Python integers: the reference the
vectorised pass geometry of the auction is checked against."""

from __future__ import annotations

import math
from collections.abc import Sequence

Point = tuple[int, int, int]
Item = tuple[Point, Point]


def rdist(a: Sequence[int], b: Sequence[int]) -> int:
    """Distance in whole centimetres, correctly rounded (half up)."""
    sq = sum((int(x) - int(y)) ** 2 for x, y in zip(a, b, strict=True))
    r = math.isqrt(sq)
    return r + (sq - r * r > r)


def fly(start: Sequence[int], items: Sequence[Item]) -> tuple[int, list[int], Point]:
    """(length cm, entry end of each item, where the drone ends) flying `items` from `start`:
    each entered by its nearer end (ties: the first), left by the other."""
    cur = tuple(int(v) for v in start)
    total, entries = 0, []
    for first, second in items:
        d0, d1 = rdist(cur, first), rdist(cur, second)
        entry = 1 if d1 < d0 else 0
        entries.append(entry)
        total += (d1 if entry else d0) + rdist(first, second)
        cur = tuple(int(v) for v in (first if entry else second))
    return total, entries, cur  # type: ignore[return-value]
