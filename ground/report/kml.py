"""The report's layers as KML 2.2 (fastkml), which Google Earth, QGroundControl and QGIS
open: one folder per layer, a shared style per kind of feature, the properties as
ExtendedData and the rejection reasons in the description."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pygeoif
from fastkml import containers, data, features, kml, styles
from fastkml.geometry import create_kml_geometry

from ground.report.layers import Feature, Style

KML_COLOURS: dict[Style, tuple[str, str | None]] = {
    # (line colour, fill colour): KML colours are aabbggrr
    "accepted": ("ff2ca02c", "402ca02c"),
    "rejected": ("ff2827d6", "302827d6"),
    "route": ("ffb47728", None),
    "capture": ("ffb47728", None),
    "gap": ("ff0000ff", "a00000ff"),
    "refly": ("ff0e7fff", None),
}
LINE_WIDTH = 2.0


def _style(kind: Style) -> styles.Style:
    line, fill = KML_COLOURS[kind]
    parts: list[Any] = [styles.LineStyle(color=line, width=LINE_WIDTH)]
    parts.append(styles.PolyStyle(color=fill, fill=True, outline=True) if fill is not None
                 else styles.PolyStyle(fill=False, outline=True))
    return styles.Style(id=kind, styles=parts)


def _value(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "; ".join(str(v) for v in value)
    return "" if value is None else str(value)


def _placemark(feature: Feature) -> features.Placemark:
    reasons = feature.properties.get("reasons")
    description = "; ".join(reasons) if reasons else None
    extended = data.ExtendedData(elements=[data.Data(name=key, value=_value(value))
                                           for key, value in feature.properties.items()])
    geometry = create_kml_geometry(pygeoif.shape(feature.geometry), tessellate=True)
    return features.Placemark(name=feature.name, description=description,
                              style_url=styles.StyleUrl(url=f"#{feature.style}"),
                              extended_data=extended, kml_geometry=geometry)


def to_kml(name: str, layers: Mapping[str, Sequence[Feature]]) -> str:
    """A KML document named `name` with one folder per layer."""
    used = sorted({f.style for layer in layers.values() for f in layer})
    folders = [containers.Folder(name=layer, features=[_placemark(f) for f in items])
               for layer, items in layers.items()]
    document = containers.Document(name=name, styles=[_style(k) for k in used],
                                   features=folders)
    return kml.KML(features=[document]).to_string(prettyprint=True)
