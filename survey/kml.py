"""KML plant layouts (the format layouts are usually exchanged in), read with fastkml: every
Placemark in the document's folders becomes a RawFeature for `survey.plant`. A Polygon is a
table; a MultiGeometry of Polygons is one table of several parts; any other geometry is
refused by the plant's checks. Overlays (pictures of the layout) carry no tables and are
skipped; a NetworkLink (content fetched from elsewhere) is refused."""

from __future__ import annotations

from typing import Any

from fastkml import config, containers, data, features, geometry, kml

from survey.limits import MAX_FEATURES
from survey.plant import PlantError, RawFeature, ident_of

ID_FIELDS = ("id", "ID", "Id")


def _ring(boundary: Any) -> list[list[float]]:
    ring = boundary.kml_geometry if boundary is not None else None
    coords = ring.kml_coordinates if ring is not None else None
    return [list(p) for p in coords.coords] if coords is not None else []


def _polygon(polygon: geometry.Polygon) -> list[list[list[float]]]:
    return [_ring(polygon.outer_boundary), *(_ring(b) for b in polygon.inner_boundaries)]


def _geometry(placemark: features.Placemark) -> tuple[Any, Any, str | None]:
    """(GeoJSON type, GeoJSON coordinates, problem) of a placemark's geometry."""
    shape = placemark.kml_geometry
    if shape is None:
        return None, None, "has no geometry"
    if isinstance(shape, geometry.Polygon):
        coordinates = _polygon(shape)
        if not coordinates[0]:
            return None, None, ("outer ring missing or unreadable (KML coordinates are "
                                "lon,lat[,alt] separated by spaces)")
        return "Polygon", coordinates, None
    if isinstance(shape, geometry.MultiGeometry):
        parts = [p for p in shape.kml_geometries if isinstance(p, geometry.Polygon)]
        others = sorted({type(p).__name__ for p in shape.kml_geometries
                         if not isinstance(p, geometry.Polygon)})
        if others:
            return None, None, (f"a MultiGeometry holding {', '.join(others)} is not a table "
                                "(Polygons only)")
        multi: list[Any] = [_polygon(p) for p in parts]
        if not multi or any(not c[0] for c in multi):
            return None, None, "a part's outer ring is missing or unreadable"
        return "MultiPolygon", multi, None
    return type(shape).__name__, None, None


def _ident(placemark: features.Placemark) -> str | None:
    extended = placemark.extended_data
    for element in extended.elements if extended is not None else ():
        fields = [(element.name, element.value)] if isinstance(element, data.Data) else [
            (d.name, d.value) for d in element.data]
        for name, value in fields:
            if name in ID_FIELDS and ident_of(value) is not None:
                return ident_of(value)
    return ident_of(placemark.id) or ident_of(placemark.name)


def _placemarks(container: Any, found: list[features.Placemark]) -> None:
    for feature in getattr(container, "features", None) or ():
        if len(found) > MAX_FEATURES:
            raise PlantError([f"more than {MAX_FEATURES} placemarks in the KML"])
        if isinstance(feature, features.Placemark):
            found.append(feature)
        elif isinstance(feature, features.NetworkLink):
            raise PlantError([f"NetworkLink {feature.name or ''!r}: layouts fetched from "
                              "elsewhere are not read; save the linked KML and give that"])
        elif isinstance(feature, containers.Document | containers.Folder):
            _placemarks(feature, found)


def kml_features(root: Any) -> list[RawFeature]:
    """The placemarks of a parsed KML document (an lxml element) as raw plant features."""
    ns = root.tag[:-3] if isinstance(root.tag, str) and root.tag.endswith("kml") else ""
    if not ns.startswith("{"):
        raise PlantError(["not a KML document (its root is not <kml> in the KML namespace)"])
    document = kml.KML.class_from_element(ns=ns, name_spaces={**config.NAME_SPACES, "kml": ns},
                                          strict=False, element=root)
    found: list[features.Placemark] = []
    _placemarks(document, found)
    raw: list[RawFeature] = []
    for index, placemark in enumerate(found):
        ident = _ident(placemark)
        where = f"placemark {index}" + (f" ({ident})" if ident else "")
        kind, coordinates, problem = _geometry(placemark)
        raw.append(RawFeature(where, ident, kind, coordinates, problem))
    return raw
