"""The auction's local metric frame: East-North-Up metres around a geodetic origin (pymap3d)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pymap3d
from numpy.typing import NDArray

Vec3 = tuple[float, float, float]


class LocalFrame:
    """ENU metres around a WGS84 origin; distances are computed here, never in degrees."""

    def __init__(self, lat: float, lon: float, alt_m: float = 0.0) -> None:
        self.origin: Vec3 = (float(lat), float(lon), float(alt_m))

    def to_enu(
        self, lat: Sequence[float], lon: Sequence[float], alt_m: Sequence[float]
    ) -> NDArray[np.float64]:
        """Rows of (east, north, up) metres for the given geodetic points."""
        if len(lat) == 0:
            return np.zeros((0, 3), dtype=np.float64)
        e, n, u = pymap3d.geodetic2enu(
            np.asarray(lat, dtype=np.float64),
            np.asarray(lon, dtype=np.float64),
            np.asarray(alt_m, dtype=np.float64),
            *self.origin,
        )
        return np.column_stack([e, n, u]).astype(np.float64)

    def point(self, lat: float, lon: float, alt_m: float) -> Vec3:
        e, n, u = self.to_enu([lat], [lon], [alt_m])[0]
        return (float(e), float(n), float(u))

    def to_geodetic(self, enu: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows of (lat, lon, alt_m) for rows of ENU metres."""
        if len(enu) == 0:
            return np.zeros((0, 3), dtype=np.float64)
        lat, lon, alt = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], *self.origin)
        return np.column_stack([lat, lon, alt]).astype(np.float64)


def south_west_corner(points: Iterable[tuple[float, float]]) -> tuple[float, float]:
    """(min lat, min lon) of (lat, lon) points: the default launch point and frame origin."""
    pts = list(points)
    if not pts:
        raise ValueError("no points to take a corner of")
    return (min(p[0] for p in pts), min(p[1] for p in pts))


def path_length(points: NDArray[np.float64]) -> float:
    """Length of the polyline through the rows of `points` (metres)."""
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
