"""GeoJSON plans: a third coordinate is ellipsoid height (RFC 7946) unless `alt_ref: "home"`,
and fence, rally and home features are the mission's safety volumes and reference."""

from __future__ import annotations

import json
from pathlib import Path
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


def test_launch_features_are_the_mission_s_sites_and_a_lone_home_is_one(tmp_path: Path) -> None:
    from ground.mission_plan import read_mission_plan

    doc = collection(
        feature("Point", [8.546, 47.3975], id="a"),
        feature("Point", [8.5455, 47.397], role="launch", name="west", drones=["2"]),
        feature("Point", [8.5475, 47.397], role="launch"))
    sites = read_geojson(doc).launch_sites
    assert [(s.name, s.lat, s.lon, s.drones) for s in sites] == [
        ("west", 47.397, 8.5455, ("2",)), ("launch-2", 47.397, 8.5475, ())]
    path = tmp_path / "plan.geojson"
    path.write_text(json.dumps(doc))
    assert read_mission_plan(path).sites == sites
    path.write_text(json.dumps(collection(feature("Point", [8.546, 47.3975], id="a"),
                                          feature("Point", [8.5455, 47.397], role="home"))))
    assert [(s.name, s.lat_lon) for s in read_mission_plan(path).sites] == [
        ("home", (47.397, 8.5455))]


@pytest.mark.parametrize(("sites", "why"), [
    ([feature("Point", [8.5455, 47.397], role="launch", drones=["1"]),
      feature("Point", [8.5465, 47.397], role="launch", drones=["1"])],
     "drone '1' is pinned to two launch sites (launch-1 and launch-2)"),
    ([feature("Point", [8.5455, 47.45], role="launch")], "km from the nearest work"),
    ([feature("Point", [8.5455, 91], role="launch")], "feature 1: launch site"),
    ([feature("Point", [8.5455, 47.397], role="launch")] * 33, "33 launch sites: at most 32"),
])
def test_bad_launch_sites_in_a_plan_are_refused_with_why(tmp_path: Path, sites: list[Any],
                                                        why: str) -> None:
    from ground.mission_plan import read_mission_plan

    path = tmp_path / "plan.geojson"
    names = [dict(s, properties=dict(s["properties"], name=f"s{k}")) if len(sites) > 2 else s
             for k, s in enumerate(sites)]
    path.write_text(json.dumps(collection(feature("Point", [8.546, 47.3975], id="a"), *names)))
    with pytest.raises(PlanError) as err:
        read_mission_plan(path)
    assert why in str(err.value)
