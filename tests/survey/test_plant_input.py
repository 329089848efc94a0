"""Reading plant layouts: GeoJSON and KML tables become targets; bad geometry and input
beyond the bounds are refused with the feature and the reason, and nothing is kept."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest

from survey import limits
from survey.bounded import MalformedInput, load_json, load_xml
from survey.files import FileProblem, read_bytes, read_plant
from survey.kml import kml_features
from survey.plant import PlantError, plant_from_features, plant_from_geojson
from tests.survey.helpers import METRE_IN_DEG, collection, feature, square

LON, LAT = -5.9876, 37.4419


def test_polygons_and_multipolygons_become_targets_with_their_ids() -> None:
    doc = collection(
        feature("T1", [square(LON, LAT)]),
        feature("T2", [[square(LON, LAT + 0.001)], [square(LON + 0.001, LAT + 0.001)]],
                kind="MultiPolygon"),
        feature(7, [square(LON, LAT + 0.002)]),
        feature("T4", [square(LON, LAT + 0.003)], in_properties=True),
        feature(None, [square(LON, LAT + 0.004)]),
    )
    plant = plant_from_geojson(doc)
    assert [t.id for t in plant.targets] == ["T1", "T2", "7", "T4", "table-5"]
    assert plant.targets[0].area_m2 == pytest.approx(100.0, rel=0.02)
    assert plant.targets[1].area_m2 == pytest.approx(200.0, rel=0.02)


def test_a_polygon_with_a_hole_keeps_the_hole() -> None:
    outer = square(LON, LAT, 20)
    hole = square(LON + 5 * METRE_IN_DEG, LAT + 5 * METRE_IN_DEG, 5)
    plant = plant_from_geojson(collection(feature("A", [outer, hole[::-1]])))
    assert plant.targets[0].area_m2 == pytest.approx(400 - 25, rel=0.02)


@pytest.mark.parametrize(("coordinates", "kind", "reason"), [
    ([[[LON, LAT], [LON + 1e-4, LAT + 1e-4], [LON + 1e-4, LAT], [LON, LAT + 1e-4], [LON, LAT]]],
     "Polygon", "self-intersecting near lon"),
    ([square(LON, LAT)[:-1]], "Polygon", "not closed"),
    ([[[450_000.0, 4_140_000.0], [450_010.0, 4_140_000.0], [450_010.0, 4_140_010.0],
       [450_000.0, 4_140_000.0]]], "Polygon", "not WGS84 lon/lat"),
    ([], "Polygon", "empty"),
    ([[]], "Polygon", "outer ring is empty"),
    ([[[LON, LAT], [LON + 1e-4, LAT], [LON, LAT]]], "Polygon", "at least 4"),
    ([[[LON, LAT], ["x", LAT], [LON, LAT + 1e-4], [LON, LAT]]], "Polygon", "not a finite"),
    ([LON, LAT], "Point", "a Point is not a table"),
    ([[square(LON, LAT)], [square(LON + 5 * METRE_IN_DEG, LAT)]], "MultiPolygon",
     "self-intersecting"),
    ([square(LON, LAT, 0.2)], "Polygon", "too small for a table"),
    ([square(LON, LAT, 2000)], "Polygon", "too large for one table"),
])
def test_bad_geometry_is_refused_naming_the_feature_and_why(
        coordinates: object, kind: str, reason: str) -> None:
    doc = collection(feature("good", [square(LON, LAT + 0.01)]),
                     feature("T-17", coordinates, kind=kind))
    with pytest.raises(PlantError) as err:
        plant_from_geojson(doc)
    assert "feature 1 (T-17)" in str(err.value)
    assert reason in str(err.value)


def test_every_problem_is_counted_and_the_first_named() -> None:
    broken = [square(LON, LAT)[:-1]]
    doc = collection(*(feature(f"T{i}", broken) for i in range(3)))
    with pytest.raises(PlantError) as err:
        plant_from_geojson(doc)
    assert len(err.value.problems) == 3
    assert str(err.value).startswith("feature 0 (T0): ")
    assert str(err.value).endswith("(and 2 more problems)")


def test_duplicate_ids_and_bad_ids_are_refused() -> None:
    with pytest.raises(PlantError, match=r"feature 1 \(A\): id 'A' is also that of feature 0"):
        plant_from_geojson(collection(feature("A", [square(LON, LAT)]),
                                      feature("A", [square(LON, LAT + 0.001)])))
    with pytest.raises(PlantError, match="is not 1-64 characters"):
        plant_from_geojson(collection(feature("x" * 65, [square(LON, LAT)])))


def test_a_projected_crs_is_refused_and_crs84_accepted() -> None:
    doc = collection(feature("A", [square(LON, LAT)]))
    doc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32630"}}
    with pytest.raises(PlantError, match="not WGS84 lon/lat"):
        plant_from_geojson(doc)
    doc["crs"]["properties"]["name"] = "urn:ogc:def:crs:OGC:1.3:CRS84"
    assert len(plant_from_geojson(doc).targets) == 1


def test_tables_spread_over_more_than_a_plan_can_span_are_refused() -> None:
    doc = collection(feature("A", [square(LON, LAT)]), feature("B", [square(LON + 0.5, LAT)]))
    with pytest.raises(PlantError, match=r"spread over 44\.3 km"):
        plant_from_geojson(doc)


def test_no_tables_at_all_is_refused() -> None:
    with pytest.raises(PlantError, match="no tables"):
        plant_from_geojson(collection())
    with pytest.raises(PlantError, match="not a GeoJSON FeatureCollection"):
        plant_from_geojson([1, 2])


def test_json_bounds_are_checked_while_parsing() -> None:
    with pytest.raises(MalformedInput, match="nested deeper than 32"):
        load_json("[" * 40 + "]" * 40)
    with pytest.raises(MalformedInput, match="nested deeper"):
        load_json("[" * 100_000 + "]" * 100_000)
    with pytest.raises(MalformedInput, match="more than 40 characters"):
        load_json('{"a": 1' + "0" * 50 + "}")
    with pytest.raises(MalformedInput, match="NaN is not a JSON number"):
        load_json('{"a": NaN}')
    with pytest.raises(MalformedInput, match=r"not valid JSON \(line 1, column 2\)"):
        load_json("{x")


def test_a_file_over_the_size_bound_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "big.geojson"
    path.write_bytes(b" " * 2048)
    with pytest.raises(FileProblem, match="2048 bytes, more than the 1024 accepted"):
        read_bytes(path, limit=1024)


def test_too_many_vertices_in_one_table_are_refused() -> None:
    n = limits.MAX_VERTICES_PER_FEATURE + 1
    ring = [[LON + 1e-5 * (k % 2), LAT + 1e-9 * k] for k in range(n)] + [[LON, LAT]]
    with pytest.raises(PlantError, match=f"{n + 1} positions, more than"):
        plant_from_geojson(collection(feature("A", [ring])))


KML_HEAD = '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'


def _ring_text(ring: list[list[float]]) -> str:
    return " ".join(f"{lon},{lat},0" for lon, lat in ring)


def _placemark(inner: str, name: str = "", extra: str = "") -> str:
    return f"<Placemark>{f'<name>{name}</name>' if name else ''}{extra}{inner}</Placemark>"


def _polygon(ring: list[list[float]]) -> str:
    return ("<Polygon><outerBoundaryIs><LinearRing><coordinates>"
            f"{_ring_text(ring)}</coordinates></LinearRing></outerBoundaryIs></Polygon>")


def _kml(*placemarks: str) -> bytes:
    body = "".join(placemarks)
    return f"{KML_HEAD}<Document><Folder><name>block A</name>{body}</Folder></Document></kml>" \
        .encode()


def test_kml_placemarks_in_folders_become_the_same_targets_as_geojson() -> None:
    rings = [square(LON, LAT), square(LON, LAT + 0.001)]
    data = _kml(
        _placemark(_polygon(rings[0]), name="label",
                   extra='<ExtendedData><Data name="id"><value>T1</value></Data></ExtendedData>'),
        _placemark(f"<MultiGeometry>{_polygon(rings[1])}"
                   f"{_polygon(square(LON + 0.001, LAT + 0.001))}</MultiGeometry>",
                   extra='<ExtendedData><SchemaData schemaUrl="#s"><SimpleData name="id">T2'
                         '</SimpleData></SchemaData></ExtendedData>'),
        _placemark(_polygon(square(LON, LAT + 0.002)), name="T3"),
    )
    kml_plant = plant_from_features(kml_features(load_xml(data)))
    geo_plant = plant_from_geojson(collection(
        feature("T1", [rings[0]]),
        feature("T2", [[rings[1]], [square(LON + 0.001, LAT + 0.001)]], kind="MultiPolygon"),
        feature("T3", [square(LON, LAT + 0.002)])))
    assert [t.id for t in kml_plant.targets] == ["T1", "T2", "T3"]
    for a, b in zip(kml_plant.targets, geo_plant.targets, strict=True):
        assert a.lonlat.equals(b.lonlat)


@pytest.mark.parametrize(("placemark", "reason"), [
    (_placemark("<Point><coordinates>1,2</coordinates></Point>", name="mast"),
     "placemark 1 (mast): a Point is not a table"),
    (_placemark(_polygon(square(LON, LAT)[:-1]), name="T9"),
     "placemark 1 (T9): outer ring is not closed"),
    (_placemark("<Polygon><outerBoundaryIs><LinearRing><coordinates>a,b 1,2"
                "</coordinates></LinearRing></outerBoundaryIs></Polygon>", name="T8"),
     "placemark 1 (T8): outer ring missing or unreadable"),
    (_placemark("", name="T7"), "placemark 1 (T7): has no geometry"),
])
def test_bad_kml_placemarks_are_refused_by_name(placemark: str, reason: str) -> None:
    data = _kml(_placemark(_polygon(square(LON, LAT + 0.01)), name="ok"), placemark)
    with pytest.raises(PlantError) as err:
        plant_from_features(kml_features(load_xml(data)))
    assert reason in str(err.value)


def test_kml_with_entities_or_a_doctype_is_refused_unexpanded() -> None:
    bomb = (b'<?xml version="1.0"?><!DOCTYPE kml [<!ENTITY a "aaaaaaaaaa">'
            b'<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;">]><kml>&b;</kml>')
    with pytest.raises(MalformedInput, match="DOCTYPE or entities"):
        load_xml(bomb)
    with pytest.raises(MalformedInput, match="XML nested deeper"):
        load_xml(b"<kml>" + b"<Folder>" * 40 + b"</Folder>" * 40 + b"</kml>")
    with pytest.raises(PlantError, match="not a KML document"):
        kml_features(load_xml(b"<svg/>"))


def test_read_plant_takes_geojson_kml_and_kmz_files(tmp_path: Path) -> None:
    ring = square(LON, LAT)
    (tmp_path / "p.geojson").write_text(json.dumps(collection(feature("T1", [ring]))))
    (tmp_path / "p.kml").write_bytes(_kml(_placemark(_polygon(ring), name="T1")))
    with zipfile.ZipFile(tmp_path / "p.kmz", "w") as kmz:
        kmz.writestr("doc.kml", _kml(_placemark(_polygon(ring), name="T1")))
    plants = [read_plant(tmp_path / name) for name in ("p.geojson", "p.kml", "p.kmz")]
    assert all([t.id for t in p.targets] == ["T1"] for p in plants)


def test_read_plant_names_the_file_and_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "plant.geojson"
    path.write_text(json.dumps(collection(feature("T1", [square(LON, LAT)[:-1]]))))
    with pytest.raises(FileProblem, match=r"plant.geojson: feature 0 \(T1\): outer ring is not"):
        read_plant(path)
    with pytest.raises(FileProblem, match="cannot read"):
        read_plant(tmp_path / "missing.geojson")
    (tmp_path / "bad.kmz").write_bytes(b"not a zip")
    with pytest.raises(FileProblem, match="not a readable KMZ"):
        read_plant(tmp_path / "bad.kmz")
