"""The planner's local ground frame: east/north metres on the plane tangent to the WGS84
ellipsoid at an origin (pymap3d), the ground at height 0. Coordinates are (lon, lat) in the
GeoJSON order everywhere in `survey`."""

from __future__ import annotations

from typing import Any

import numpy as np
import pymap3d
import shapely
from numpy.typing import ArrayLike, NDArray

Points = NDArray[np.float64]


class EnuFrame:
    """East-north metres around a (lon, lat) origin; distances are computed here, never in
    degrees. Works at any latitude; accurate to millimetres over the few kilometres of a plant."""

    def __init__(self, lon: float, lat: float) -> None:
        self.origin = (float(lon), float(lat))

    def to_enu(self, lonlat: ArrayLike) -> Points:
        """Rows of (east, north) metres for rows of (lon, lat) degrees."""
        pts = np.asarray(lonlat, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2), dtype=np.float64)
        lon0, lat0 = self.origin
        e, n, _ = pymap3d.geodetic2enu(pts[:, 1], pts[:, 0], 0.0, lat0, lon0, 0.0)
        return np.column_stack([e, n]).astype(np.float64)

    def to_lonlat(self, enu: ArrayLike) -> Points:
        """Rows of (lon, lat) degrees for rows of (east, north) metres on the ground."""
        pts = np.asarray(enu, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2), dtype=np.float64)
        lon0, lat0 = self.origin
        lat, lon, _ = pymap3d.enu2geodetic(pts[:, 0], pts[:, 1], 0.0, lat0, lon0, 0.0)
        return np.column_stack([lon, lat]).astype(np.float64)

    def geometry_to_enu(self, geometry: Any) -> Any:
        """A shapely geometry in (lon, lat) mapped to (east, north) metres."""
        return shapely.transform(geometry, self.to_enu)

    def geometry_to_lonlat(self, geometry: Any) -> Any:
        """A shapely geometry in (east, north) metres mapped to (lon, lat)."""
        return shapely.transform(geometry, self.to_lonlat)


def frame_for(lonlat_bounds: tuple[float, float, float, float]) -> EnuFrame:
    """The frame centred on a (min lon, min lat, max lon, max lat) box."""
    lon_min, lat_min, lon_max, lat_max = lonlat_bounds
    return EnuFrame((lon_min + lon_max) / 2, (lat_min + lat_max) / 2)
