"""The live view's picture of the fleet (sans-IO): drones, routes, progress, tracks, the timeline
and the plant layers a coverage plan adds."""

from __future__ import annotations

import msgspec

from agent.kb.facts import AssignmentFact, DroneFact, Facts, MissionSpec, Target
from agent.kb.state import MissionState
from agent.messages import RejectThumbnail
from ground.web.model import MAX_TRACK_POINTS, SILENT_AFTER_S, FleetPicture, Heard
from ground.web.plant import PlantLayers, plan_layers
from ground.web.schema import CoverageDoc, FootprintDoc, GapDoc, StateDoc, TableDoc
from ground.web.timeline import SPLIT_AFTER_S
from survey.camera import camera_preset
from survey.planner import PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.synth import fixed_tilt_plant
from swarmlink import MembershipEvent
from tests.web.support import assignments, inspected, merged, rejected, roundtrip, spec, status

JPEG = b"\xff\xd8\xff\xe0" + b"\0" * 100


def mission_picture(**routes: list[str]) -> tuple[FleetPicture, MissionState]:
    state = MissionState()
    picture = FleetPicture("fleet", max_attempts=3)
    mission = spec()
    picture.facts(merged(state, Facts(mission.mission_id, spec=mission)), state, 1000.0)
    picture.facts(merged(state, assignments(mission, routes)), state, 1001.0)
    return picture, state


def heard(state: MissionState, *reachable: str,
          thumbnails: dict[str, RejectThumbnail] | None = None) -> Heard:
    return Heard(state, frozenset(reachable), thumbnails or {})


def test_drones_carry_position_heading_state_battery_work_and_route() -> None:
    picture, state = mission_picture(**{"1": ["w0", "w1"], "2": ["w2", "w3", "w4"]})
    picture.status(status("1", state.mission_id, heading_deg=271.5, work="w0"), "1", 1002.0)
    doc = picture.document(heard(state, "1", "2"), 1002.5)
    one, two = doc.drones
    assert (one.id, one.lat, one.heading, one.battery, one.work) == (
        "1", 37.4419, 271.5, 80.0, "w0")
    assert (one.state, one.link, one.heard_at) == ("inspecting 1/3", "ok", 1002.0)
    assert doc.routes == {"1": ("w0", "w1"), "2": ("w2", "w3", "w4")}
    assert two.lat is None and two.state == "unknown" and two.heard_at is None
    assert roundtrip(doc, StateDoc) == doc


def test_an_unreachable_drone_is_lost_and_a_quiet_one_silent() -> None:
    picture, state = mission_picture(**{"1": ["w0"], "2": ["w1"]})
    for drone in ("1", "2"):
        picture.status(status(drone, state.mission_id), drone, 1000.0)
    doc = picture.document(heard(state, "1"), 1000.0 + SILENT_AFTER_S + 1)
    assert [(d.id, d.state, d.link) for d in doc.drones] == [
        ("1", "inspecting 1/3", "silent"), ("2", "lost", "lost")]
    assert doc.drones[1].reported_state == "inspecting 1/3"


def test_a_status_that_claims_another_drone_is_ignored() -> None:
    picture, state = mission_picture(**{"1": ["w0"]})
    picture.status(status("2", state.mission_id), "1", 1000.0)
    assert "2" not in picture.statuses


def test_no_position_yet_is_not_null_island() -> None:
    picture, state = mission_picture(**{"1": ["w0"]})
    picture.status(status("1", state.mission_id, lat=0.0, lon=0.0), "1", 1000.0)
    drone = picture.document(heard(state, "1"), 1000.0).drones[0]
    assert (drone.lat, drone.lon, drone.alt) == (None, None, None)
    assert "1" not in picture.tracks


def test_progress_counts_inspected_failed_and_rejected_work() -> None:
    picture, state = mission_picture(**{"1": ["w0", "w1", "w2"], "2": ["w3", "w4", "w5"]})
    mission = state.spec
    assert mission is not None
    picture.facts(merged(state, inspected(mission, "w0", "1")), state, 1010.0)
    for attempt in range(3):
        picture.facts(merged(state, rejected(mission, "w3", "2", f"2-w3-{attempt}")), state,
                      1011.0)
    doc = picture.document(heard(state, "1", "2"), 1012.0)
    p = doc.progress
    assert (p.total, p.inspected, p.failed, p.assigned, p.done) == (6, 1, 1, 4, 2)
    assert (p.rejected_captures, p.auctions, p.unit) == (3, 1, "waypoint")
    assert doc.coverage == CoverageDoc(kind="points", fraction=round(1 / 6, 4))
    assert {w.id: w.state for w in doc.plant.waypoints}["w3"] == "failed"
    assert doc.routes["1"] == ("w1", "w2")


def test_a_rejection_shows_its_thumbnail_once_the_drone_sent_it() -> None:
    picture, state = mission_picture(**{"1": ["w0"]})
    mission = state.spec
    assert mission is not None
    picture.facts(merged(state, rejected(mission, "w0", "1", "1-w0-ab")), state, 1005.0)
    before = picture.document(heard(state, "1"), 1006.0).rejections
    assert [(r.capture_id, r.thumbnail, r.lat) for r in before] == [
        ("1-w0-ab", None, mission.waypoints[0].lat)]
    thumb = RejectThumbnail(mission_id=mission.mission_id, capture_id="1-w0-ab",
                            waypoint_id="w0", lat=37.5, lon=-5.9, reasons=("blur",), jpeg=JPEG)
    after = picture.document(heard(state, "1", thumbnails={"1-w0-ab": thumb}), 1007.0)
    assert after.rejections[0].thumbnail == "/api/thumbnails/1-w0-ab.jpg"
    assert (after.rejections[0].lat, after.rejections[0].lon) == (37.5, -5.9)
    assert after.rejections[0].reasons == ("blur: sharpness 0.4 < 0.85",)


def test_tracks_grow_while_flying_and_thin_out_past_their_bound() -> None:
    picture, state = mission_picture(**{"1": ["w0"]})
    for i in range(MAX_TRACK_POINTS + 10):
        picture.status(status("1", state.mission_id, lat=37.0 + i * 1e-4), "1", 1000.0 + i)
    picture.status(status("1", state.mission_id, lat=38.0, in_air=False), "1", 9999.0)
    track = picture.tracks["1"]
    assert track.epoch == 1
    assert MAX_TRACK_POINTS // 2 <= len(track.points) <= MAX_TRACK_POINTS
    assert track.points[0] == (-5.9876, 37.0)
    assert track.points[-1][1] == 37.0 + (MAX_TRACK_POINTS + 9) * 1e-4  # the last one kept
    close = status("1", state.mission_id, lat=track.points[-1][1] + 1e-6)  # 0.1 m further
    picture.status(close, "1", 10000.0)
    assert len(picture.tracks["1"].points) == len(track.points)


def test_the_timeline_tells_losses_auctions_hand_offs_restarts_and_rejections() -> None:
    picture, state = mission_picture(**{"1": ["w0"], "2": ["w1"]})
    mission = state.spec
    assert mission is not None
    picture.membership(MembershipEvent("joined", "2"), 1002.0)
    picture.membership(MembershipEvent("lost", "2"), 1003.0)
    picture.membership(MembershipEvent("joined", "2"), 1004.0)
    picture.facts(merged(state, rejected(mission, "w0", "1", "1-w0-x")), state, 1005.0)
    picture.facts(merged(state, Facts(mission.mission_id, drones=(
        DroneFact("1", 0, "low battery: 21 %"), DroneFact("2", 1)))), state, 1006.0)
    kinds = [(e.kind, e.drone_id) for e in picture.timeline.events]
    assert kinds == [("mission", None), ("auction", "1"), ("joined", "2"), ("lost", "2"),
                     ("rejoined", "2"), ("rejected", "1"), ("handoff", "1"), ("restart", "2")]
    texts = [e.text for e in picture.timeline.events]
    assert "(mission start)" in texts[1] and "1, 2" in texts[1]
    assert "low battery: 21 %" in texts[6]
    assert [e.seq for e in picture.timeline.events] == list(range(1, 9))


def test_digests_apart_for_a_while_are_a_split_and_one_digest_again_a_merge() -> None:
    picture, state = mission_picture(**{"1": ["w0"], "2": ["w1"], "3": ["w2"]})
    mid = state.mission_id

    def report(t: float, digests: dict[str, str]) -> None:
        for drone, digest in digests.items():
            picture.status(status(drone, mid, digest=digest), drone, t)
        picture.tick(heard(state, "1", "2", "3"), t)

    report(1000.0, {"1": "a", "2": "a", "3": "b"})  # a fact still travelling
    report(1001.0, {"1": "a", "2": "a", "3": "a"})
    report(1002.0, {"1": "c", "2": "c", "3": "b"})
    report(1002.0 + SPLIT_AFTER_S, {"1": "d", "2": "d", "3": "e"})
    report(1010.0, {"1": "f", "2": "f", "3": "f"})
    events = [(e.kind, e.text) for e in picture.timeline.events if e.kind in ("split", "merged")]
    assert events == [("split", "fleet split: the knowledge differs between 1,2 | 3"),
                      ("merged", "knowledge merged: one state across drones 1, 2, 3")]


def test_a_new_mission_starts_a_fresh_picture() -> None:
    picture, state = mission_picture(**{"1": ["w0"]})
    old = state.spec
    assert old is not None
    picture.status(status("1", old.mission_id), "1", 1000.0)
    picture.facts(merged(state, rejected(old, "w0", "1", "1-w0-y")), state, 1001.0)
    newer = spec(issued_at=2000.0, name="second")
    picture.facts(merged(state, Facts(newer.mission_id, spec=newer)), state, 2000.0)
    doc = picture.document(heard(state, "1"), 2001.0)
    assert doc.mission is not None and doc.mission.name == "second"
    assert doc.rejections == () and doc.tracks == {}
    assert doc.progress.unassigned == 6


def test_a_coverage_plan_adds_tables_footprints_gaps_and_area_coverage() -> None:
    ring = ((-5.9876, 37.4419), (-5.9875, 37.4419), (-5.9875, 37.4420), (-5.9876, 37.4419))
    layers = PlantLayers(
        tables=(TableDoc(id="T1", ring=ring),),
        footprints=(FootprintDoc(capture_id="1-p1-a", drone_id="1", ring=ring, accepted=True),),
        gaps=(GapDoc(id="p1~3", pass_id="p1", line=ring[:2]),),
        coverage=CoverageDoc(kind="area", fraction=0.9, target_m2=100.0, uncovered_m2=10.0),
    )
    state = MissionState()
    picture = FleetPicture("fleet", 3, plant=lambda _state, _statuses: layers)
    mission = spec()
    picture.facts(merged(state, Facts(mission.mission_id, spec=mission)), state, 1000.0)
    doc = picture.document(heard(state), 1000.0)
    assert doc.plant.tables == layers.tables and doc.footprints == layers.footprints
    assert doc.gaps == layers.gaps and doc.coverage.kind == "area"
    assert msgspec.json.decode(msgspec.json.encode(doc))["coverage"]["uncovered_m2"] == 10.0


def test_all_routes_at_once_are_each_drones_route() -> None:
    state = MissionState()
    mission = spec()
    state.merge(Facts(mission.mission_id, spec=mission))
    state.merge(assignments(mission, {"1": ["w0", "w1", "w2"], "2": ["w3", "w4", "w5"]}))
    state.merge(Facts(mission.mission_id, assignments=(  # a later auction moves w4 and w1
        AssignmentFact("w4", "1", "a2", 2, "2", 5, 0),
        AssignmentFact("w1", "2", "a2", 2, "2", 5, 1),
    )))
    state.merge(inspected(mission, "w0", "1"))
    for attempt in range(3):
        state.merge(rejected(mission, "w5", "2", f"2-w5-{attempt}"))
    expected = {d: state.route_of(d, 3) for d in ("1", "2")}
    assert state.routes(3) == expected == {"1": ["w2", "w4"], "2": ["w3", "w1"]}


def test_a_coverage_plan_file_draws_its_tables_and_passes_in_the_missions_state() -> None:
    plan = plan_coverage(plant_from_geojson(fixed_tilt_plant()), camera_preset("thermal-640"),
                         PlanSettings(gsd_m=0.03))
    first, second = plan.passes[0], plan.passes[1]
    state = MissionState()
    mission = MissionSpec.create("fleet", "passes", 1000.0, 32.5, (
        Target(first.id, *reversed(plan.pass_ends_lonlat(first)[0])),))
    picture = FleetPicture("fleet", 3, plant=plan_layers(plan))
    picture.facts(merged(state, Facts(mission.mission_id, spec=mission)), state, 1000.0)
    picture.facts(merged(state, assignments(mission, {"2": [first.id]})), state, 1001.0)
    doc = picture.document(heard(state), 1002.0)
    assert len(doc.plant.tables) == len(plan.targets)
    assert {t.id for t in doc.plant.tables} == {t.id for t in plan.targets}
    ring = doc.plant.tables[0].ring
    assert ring[0] == ring[-1] and len(ring) >= 4
    passes = {p.id: p for p in doc.plant.passes}
    assert len(passes) == len(plan.passes)
    assert (passes[first.id].state, passes[first.id].drone_id) == ("assigned", "2")
    assert (passes[second.id].state, passes[second.id].drone_id) == ("unassigned", None)
    assert passes[first.id].line == plan.pass_ends_lonlat(first)
    assert doc.progress.unit == "pass"
