"""Launch sites, sans-IO: LAT,LON parsing, the checks, the drones' assignment to sites, and
the plan file's launch features written and read back."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from survey.launch_sites import (
    MAX_SITES,
    LaunchSite,
    LaunchSiteError,
    assign_drones,
    check_sites,
    misplaced,
    parse_lat_lon,
    site_feature,
    site_from_feature,
    site_of,
    sites_from_options,
)
from survey.plan_doc import PlanDocumentError, plan_from_document, plan_to_document
from tests.agent.plans import small_plan

A, B, C = (LaunchSite("a", 37.0, -6.0), LaunchSite("b", 37.001, -6.0),
           LaunchSite("c", 37.002, -6.0))
IDS = [str(i + 1) for i in range(7)]


def test_lat_lon_is_parsed_once_for_every_command() -> None:
    assert parse_lat_lon("37.4419,-5.9869") == (37.4419, -5.9869)
    assert parse_lat_lon(" 0 , 180 ") == (0.0, 180.0)
    sites = sites_from_options(["37,-6", "37.001,-6"])
    assert [s.name for s in sites] == ["launch-1", "launch-2"]
    assert sites[1].lat_lon == (37.001, -6.0)


@pytest.mark.parametrize(("text", "why"), [
    ("north", "expected LAT,LON"),
    ("37.1", "expected LAT,LON"),
    ("37,-6,50", "expected LAT,LON"),
    ("37;-6", "expected LAT,LON"),
    ("", "expected LAT,LON"),
    ("91,0", "not a WGS84 latitude"),
    ("0,-180.5", "not a WGS84 latitude"),
    ("nan,0", "not a finite"),
    ("0,inf", "not a finite"),
])
def test_a_bad_lat_lon_names_the_option_and_the_text(text: str, why: str) -> None:
    with pytest.raises(LaunchSiteError) as err:
        parse_lat_lon(text)
    assert str(err.value).startswith(f"--launch {text!r}: ") and why in str(err.value)
    assert "\n" not in str(err.value)


def test_without_pins_each_site_gets_its_share_in_site_order() -> None:
    got = assign_drones([A, B, C], IDS)
    assert [s.drones for s in got] == [("1", "2", "3"), ("4", "5"), ("6", "7")]
    assert [s.drones for s in assign_drones([A, B], ["1", "2", "3"])] == [("1", "2"), ("3",)]
    assert [s.drones for s in assign_drones([A, B, C], ["1"])] == [("1",), (), ()]


def test_pinned_drones_stay_at_their_site_and_the_rest_fill_up_the_others() -> None:
    pinned = [A, replace(B, drones=("1", "2")), C]
    got = assign_drones(pinned, IDS)
    assert [s.drones for s in got] == [("3", "4", "5"), ("1", "2"), ("6", "7")]
    crowded = [replace(A, drones=("1", "2", "3", "4", "5")), B]  # more pinned than its share
    assert [s.drones for s in assign_drones(crowded, IDS)] == [("1", "2", "3", "4", "5"),
                                                               ("6", "7")]
    assert site_of(got)["1"].name == "b" and site_of(got)["7"].name == "c"


@given(n=st.integers(1, 40), sites=st.integers(1, 8), data=st.data())
def test_every_drone_is_at_exactly_one_site_and_shares_differ_by_at_most_one(
        n: int, sites: int, data: st.DataObject) -> None:
    ids = [str(i + 1) for i in range(n)]
    pins = data.draw(st.lists(st.tuples(st.sampled_from(ids), st.integers(0, sites - 1)),
                              unique_by=lambda p: p[0], max_size=n))
    chosen = [LaunchSite(f"s{k}", 37.0 + k * 1e-3, -6.0,
                         tuple(d for d, at in pins if at == k)) for k in range(sites)]
    got = assign_drones(chosen, ids)
    flat = [d for s in got for d in s.drones]
    assert sorted(flat, key=int) == ids
    for site, asked in zip(got, chosen, strict=True):
        assert set(asked.drones) <= set(site.drones)
        assert list(site.drones) == sorted(site.drones, key=int)
    if not pins:
        sizes = [len(s.drones) for s in got]
        assert max(sizes) - min(sizes) <= 1 and sizes == sorted(sizes, reverse=True)


@pytest.mark.parametrize(("sites", "why"), [
    ([replace(A, drones=("1",)), replace(B, drones=("2", "1"))],
     "drone '1' is pinned to two launch sites (a and b)"),
    ([A, replace(B, name="a")], "launch site name 'a' is used twice"),
    ([LaunchSite(f"s{k}", 37.0, -6.0) for k in range(MAX_SITES + 1)],
     f"{MAX_SITES + 1} launch sites: at most {MAX_SITES}"),
    ([A, LaunchSite("far", 37.05, -6.0)], "launch site far (37.050000, -6.000000) is 5.5 km"),
])
def test_bad_sites_are_refused_with_which_and_why(sites: list[LaunchSite], why: str) -> None:
    with pytest.raises(LaunchSiteError) as err:
        check_sites(sites, [(37.0005, -6.0)])
    assert why in str(err.value)


def test_a_pin_of_a_drone_not_in_the_fleet_is_refused() -> None:
    with pytest.raises(LaunchSiteError, match="pins drone '9', which is not one of the fleet"):
        assign_drones([replace(A, drones=("9",))], ["1", "2"])
    with pytest.raises(LaunchSiteError, match="no launch site"):
        assign_drones([], ["1"])


def test_a_site_feature_reads_back_as_the_site() -> None:
    site = LaunchSite("north pad", 37.4419123, -5.9869456, ("2", "5"))
    assert site_from_feature(site_feature(site), "feature 3", 0) == site
    bare = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-6, 37]},
            "properties": {"role": "launch"}}
    assert site_from_feature(bare, "feature 0", 1) == LaunchSite("launch-2", 37.0, -6.0)


@pytest.mark.parametrize(("feature", "why"), [
    ({"geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}}, "is a Point"),
    ({"geometry": {"type": "Point", "coordinates": [0, 95]}}, "not a WGS84 latitude"),
    ({"geometry": {"type": "Point", "coordinates": ["0", 5]}}, "is a Point"),
    ({"geometry": {"type": "Point", "coordinates": [0, 5]},
      "properties": {"drones": "1,2"}}, "drones must be a list"),
    ({"geometry": {"type": "Point", "coordinates": [0, 5]},
      "properties": {"drones": [{"id": 1}]}}, "drone id"),
    ({"geometry": {"type": "Point", "coordinates": [0, 5]},
      "properties": {"name": ""}}, "name '' must be 1-64"),
])
def test_a_malformed_site_feature_says_where_and_why(feature: dict[str, object],
                                                     why: str) -> None:
    with pytest.raises(LaunchSiteError) as err:
        site_from_feature(feature, "feature 4", 0)
    assert str(err.value).startswith("feature 4: ") and why in str(err.value)


def test_a_coverage_plan_keeps_its_launch_sites_through_the_file() -> None:
    plan = small_plan(rows=2, tables=1)
    lon, lat = plan.frame.to_lonlat([(-20.0, -20.0)])[0]
    sites = (LaunchSite("west", float(lat), float(lon), ("2",)),
             LaunchSite("east", float(lat), float(lon) + 0.001))
    doc = plan_to_document(replace(plan, launch_sites=sites))
    back = plan_from_document(doc)
    assert [(s.name, s.drones) for s in back.launch_sites] == [("west", ("2",)), ("east", ())]
    for got, wrote in zip(back.launch_sites, sites, strict=True):
        assert math.isclose(got.lat, wrote.lat, abs_tol=1e-7)
        assert math.isclose(got.lon, wrote.lon, abs_tol=1e-7)
    assert plan_from_document(plan_to_document(plan)).launch_sites == ()
    far = replace(plan, launch_sites=(LaunchSite("far", float(lat) + 0.1, float(lon)),))
    with pytest.raises(PlanDocumentError, match=r"far .* km from the nearest work"):
        plan_from_document(plan_to_document(far))


def test_a_drone_standing_away_from_its_site_is_named_with_how_far() -> None:
    assigned = assign_drones([A, B], ["1", "2", "3"])  # 1, 2 at a; 3 at b (111 m north)
    positions = {"1": (37.0, -6.0), "2": (37.001, -6.0), "3": (37.001, -6.0)}
    [(drone, site, metres)] = misplaced(assigned, positions)
    assert (drone, site.name) == ("2", "a") and metres == pytest.approx(111, abs=1)
    assert misplaced(assigned, {"2": (math.nan, math.nan)}) == []
