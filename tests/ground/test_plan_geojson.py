"""GeoJSON plans: a third coordinate is ellipsoid height (RFC 7946) unless `alt_ref: "home"`,
and fence, rally and home features are the mission's safety volumes and reference."""

from __future__ import annotations

from typing import Any

import pytest

from ground.plan_geojson import read_geojson
from ground.plan_values import PlanError


def feature(kind: str, coords: Any, **props: Any) -> dict[str, Any]:
    return {"type": "Feature", "properties": props,
            "geometry": {"type": kind, "coordinates": coords}}


def collection(*features: dict[str, Any]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": list(features)}


def test_third_coordinates_are_ellipsoid_heights_referred_to_the_home_point() -> None:
    contents = read_geojson(collection(
        feature("Point", [8.5455, 47.397, 540.0], role="home"),
        feature("Point", [8.546, 47.3975, 570.0], id="a"),
        feature("Point", [8.546, 47.3976, 25.0], id="b", alt_ref="home"),
        feature("Point", [8.546, 47.3977, 999.0], id="c", alt_m=30),
        feature("Point", [8.546, 47.3978, 700.0], id="d")))
    assert [(t.id, t.alt_m) for t in contents.targets] == [("a", 30.0), ("b", 25.0),
                                                          ("c", 30.0)]
    assert [(n.where, n.action) for n in contents.notes] == [("feature 4 (d)", "refused")]
    assert "over the 120 m ceiling" in contents.notes[0].why


def test_without_a_home_an_ellipsoid_height_is_refused_with_the_way_out() -> None:
    contents = read_geojson(collection(feature("Point", [8.546, 47.3975, 570.0], id="a"),
                                       feature("Point", [8.546, 47.3976], id="b")))
    assert [t.id for t in contents.targets] == ["b"]
    assert 'alt_ref: "home"' in contents.notes[0].why


def test_fence_and_rally_features_are_the_safety_volumes() -> None:
    ring = [[8.54, 47.39], [8.55, 47.39], [8.55, 47.40], [8.54, 47.40], [8.54, 47.39]]
    contents = read_geojson(collection(
        feature("Point", [8.546, 47.3975], id="a"),
        feature("Polygon", [ring], role="fence"),
        feature("Point", [8.545, 47.395], role="fence", inclusion=False, radius_m=10),
        feature("Point", [8.545, 47.396], role="rally", alt_m=30)))
    volumes = contents.safety
    assert len(volumes.polygons[0].vertices) == 4 and not volumes.circles[0].inclusion
    assert volumes.rally[0].alt_m == 30
    with pytest.raises(PlanError, match="feature 1: a fence ring needs"):
        read_geojson(collection(feature("Point", [8.546, 47.3975]),
                                feature("Polygon", [ring[:3]], role="fence")))
