"""Plan files and the PV-plant layout: what they yield, and errors that say where and why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from auction.geo import LocalFrame
from ground.plan_file import PlanError, read_plan
from ground.pv_layout import pv_plant_layout


def _write(tmp_path: Path, name: str, content: object) -> Path:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def _point(lon: float, lat: float, **props: object) -> dict[str, object]:
    return {"type": "Feature", "properties": props,
            "geometry": {"type": "Point", "coordinates": [lon, lat]}}


def test_geojson_points_and_panel_row_lines(tmp_path: Path) -> None:
    row = {"type": "Feature", "id": "R7", "properties": {"alt_m": 15},
           "geometry": {"type": "LineString", "coordinates": [[8.0, 47.0], [8.001, 47.0]]}}
    doc = {"type": "FeatureCollection",
           "features": [_point(8.0, 47.1, id="a"), _point(8.2, 47.2), row]}
    got = read_plan(_write(tmp_path, "plan.geojson", doc))
    assert [(p.id, p.lat, p.lon, p.alt_m, p.row) for p in got] == [
        ("a", 47.1, 8.0, None, ""), ("wp2", 47.2, 8.2, None, ""),
        ("R7-0", 47.0, 8.0, 15.0, "R7"), ("R7-1", 47.0, 8.001, 15.0, "R7")]
    assert got[0].to_auction(20.0).alt_m == 20.0


@pytest.mark.parametrize(("features", "message"), [
    ([_point(8.0, 95.0, id="north")], r"feature 0 \(north\): lat 95.0 outside"),
    ([_point(8.0, 47.0, id="a"), _point(8.1, 47.0, id="a")], "'a' appears twice"),
    ([{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon",
                                                         "coordinates": []}}],
     "feature 0: geometry 'Polygon' is not supported"),
    ([{"type": "Feature", "geometry": {"type": "Point", "coordinates": ["x", 1]}}],
     "feature 0: lat 1 outside|feature 0: lon 'x' is not a number"),
])
def test_bad_geojson_names_the_feature(tmp_path: Path, features: list[object],
                                       message: str) -> None:
    path = _write(tmp_path, "bad.geojson", {"type": "FeatureCollection", "features": features})
    with pytest.raises(PlanError, match=message):
        read_plan(path)


def test_csv_with_or_without_header_and_errors_by_line(tmp_path: Path) -> None:
    got = read_plan(_write(tmp_path, "a.csv", "id,lat,lon,alt_m\nw1,47.0,8.0,30\nw2,47.1,8.1\n"))
    assert [(p.id, p.alt_m) for p in got] == [("w1", 30.0), ("w2", None)]
    assert len(read_plan(_write(tmp_path, "b.csv", "w1,47.0,8.0\n"))) == 1
    with pytest.raises(PlanError, match=r"b2.csv: line 3: lat 'north' is not a number"):
        read_plan(_write(tmp_path, "b2.csv", "id,lat,lon\nw1,47,8\nw2,north,8\n"))
    with pytest.raises(PlanError, match="line 1: expected id,lat,lon"):
        read_plan(_write(tmp_path, "c.csv", "w1,47.0\n"))


def test_qgroundcontrol_plan_waypoints(tmp_path: Path) -> None:
    items = [{"type": "SimpleItem", "command": 22, "doJumpId": 1, "params": [0] * 7},
             {"type": "SimpleItem", "command": 16, "doJumpId": 2,
              "params": [0, 0, 0, None, 47.5, 8.5, 25]}]
    plan = {"fileType": "Plan", "version": 1, "mission": {"items": items}}
    got = read_plan(_write(tmp_path, "m.plan", plan))
    assert [(p.id, p.lat, p.lon, p.alt_m) for p in got] == [("wp2", 47.5, 8.5, 25.0)]
    items.append({"type": "ComplexItem", "complexItemType": "survey"})
    with pytest.raises(PlanError, match=r"mission item 2 \(survey\): has no Transect"):
        read_plan(_write(tmp_path, "m2.plan", plan))


def test_unreadable_or_empty_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match="cannot read"):
        read_plan(tmp_path / "missing.geojson")
    with pytest.raises(PlanError, match="not valid JSON"):
        read_plan(_write(tmp_path, "x.geojson", "{nope"))
    with pytest.raises(PlanError, match="no waypoints"):
        read_plan(_write(tmp_path, "e.geojson", {"type": "FeatureCollection", "features": []}))


def test_pv_layout_is_deterministic_rows_in_blocks_of_a_plausible_size() -> None:
    a, b = pv_plant_layout(108, seed=3), pv_plant_layout(108, seed=3)
    assert a == b and len(a) == 108 and len({p.id for p in a}) == 108
    assert pv_plant_layout(108, seed=4) != a
    frame = LocalFrame(min(p.lat for p in a), min(p.lon for p in a))
    enu = frame.to_enu([p.lat for p in a], [p.lon for p in a], [0.0] * len(a))
    span = enu.max(axis=0) - enu.min(axis=0)
    assert 50 < span[0] < 1000 and 50 < span[1] < 1000
    block = [p.id.split("-")[0] for p in a]
    gaps = sorted({round(float(((enu[i] - enu[i + 1]) ** 2).sum() ** 0.5), 1)
                   for i in range(len(a) - 1) if block[i] == block[i + 1]})
    assert len(gaps) == 1 and 6.0 <= gaps[0] <= 9.0, "rows of a block are evenly pitched"
