"""The sans-IO mission protocol: PX4's handshake quirks, and property tests over any
sequence of mission messages (hypothesis), which must leave it consistent."""

from __future__ import annotations

import math
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_sim.dialect import mavlink as M
from mavlink_sim.events import MissionReplaced
from mavlink_sim.mission import MAX_ITEMS, check_item
from mavlink_sim.mission_protocol import PROTOCOL_TIMEOUT_S, MissionProtocol, State

GCS = (245, 190)
OTHER = (246, 191)
NAN = math.nan


def item(
    seq: int,
    *,
    lat: float = 35.38,
    lon: float = -120.06,
    z: float = 20.0,
    command: int = M.MAV_CMD_NAV_WAYPOINT,
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    current: int = 0,
) -> Any:
    return M.MAVLink_mission_item_int_message(
        1,
        1,
        seq,
        frame,
        command,
        current,
        1,
        0.0,
        2.0,
        0.0,
        NAN,
        round(lat * 1e7),
        round(lon * 1e7),
        z,
        0,
    )


def messages(out: list[Any], kind: str) -> list[Any]:
    return [o for o in out if hasattr(o, "get_type") and o.get_type() == kind]


def upload(proto: MissionProtocol, items: list[Any], now: float = 0.0) -> list[Any]:
    out = proto.handle(M.MAVLink_mission_count_message(1, 1, len(items), 0), GCS, now)
    for it in items:
        out += proto.handle(it, GCS, now)
    return out


def test_first_upload_of_a_link_is_asked_with_a_legacy_request_as_px4_does():
    proto = MissionProtocol(sysid=1)
    out = proto.handle(M.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 0.0)
    assert [m.get_type() for m in out] == ["MISSION_REQUEST"]
    out = proto.handle(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_UNSUPPORTED, 0), GCS, 0.0)
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 0)]


def test_a_silent_partner_gets_requests_repeated_then_the_transfer_times_out():
    proto = MissionProtocol(sysid=1)
    proto.handle(M.MAVLink_mission_count_message(1, 1, 3, 0), GCS, 0.0)
    assert messages(proto.tick(0.3), "MISSION_REQUEST")[0].seq == 0
    assert proto.tick(0.31) == []  # not again before 250 ms
    out = proto.tick(PROTOCOL_TIMEOUT_S + 0.1)
    assert proto.state is State.IDLE
    assert any(getattr(o, "text", "") == "Operation timeout" for o in out)


def test_a_second_partner_cannot_interleave_an_upload():
    proto = MissionProtocol(sysid=1)
    proto.handle(M.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 0.0)
    out = proto.handle(M.MAVLink_mission_count_message(1, 1, 5, 0), OTHER, 0.0)
    (ack,) = messages(out, "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ERROR and (ack.target_system, ack.target_component) == OTHER
    assert proto.partner == GCS and proto.transfer_count == 2


def test_upload_then_download_returns_the_items_and_flags_the_current_one():
    proto = MissionProtocol(sysid=1)
    items = [item(0), item(1, current=1), item(2, command=M.MAV_CMD_NAV_LAND)]
    out = upload(proto, items)
    assert messages(out, "MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED
    assert proto.mission.current == 1
    out = proto.handle(M.MAVLink_mission_request_list_message(1, 1, 0), GCS, 1.0)
    assert messages(out, "MISSION_COUNT")[0].count == 3
    got = [
        messages(
            proto.handle(M.MAVLink_mission_request_int_message(1, 1, s, 0), GCS, 1.0),
            "MISSION_ITEM_INT",
        )[0]
        for s in range(3)
    ]
    assert [g.command for g in got] == [it.command for it in items]
    assert [(g.x, g.y, g.z) for g in got] == [(it.x, it.y, it.z) for it in items]
    assert [g.current for g in got] == [0, 1, 0]
    assert all(g.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT for g in got)  # PX4's int frame
    proto.handle(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, 0), GCS, 1.0)
    assert proto.state is State.IDLE


def test_a_repeated_last_item_after_the_final_ack_is_acked_again():
    proto = MissionProtocol(sysid=1)
    upload(proto, [item(0), item(1)])
    out = proto.handle(item(1), GCS, 0.5)
    assert messages(out, "MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED


def test_messages_for_another_system_are_ignored():
    proto = MissionProtocol(sysid=1)
    assert proto.handle(M.MAVLink_mission_count_message(7, 1, 2, 0), GCS, 0.0) == []
    assert proto.state is State.IDLE


# --- property tests ---------------------------------------------------------------------

coords = st.one_of(st.floats(-200, 200, allow_nan=False), st.just(NAN), st.just(35.38))
frames = st.sampled_from(
    [
        M.MAV_FRAME_GLOBAL,
        M.MAV_FRAME_MISSION,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_FRAME_LOCAL_NED,
        99,
    ]
)
commands = st.sampled_from(
    [
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_DO_CHANGE_SPEED,
        M.MAV_CMD_NAV_LAND,
        M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_DO_JUMP,
        M.MAV_CMD_NAV_RALLY_POINT,
        M.MAV_CMD_NAV_FENCE_RETURN_POINT,
        M.MAV_CMD_USER_1,
    ]
)
params = st.one_of(st.floats(-10, 100, allow_nan=False), st.just(NAN))
seqs = st.integers(0, 6)
types = st.sampled_from([0, 0, 0, 1, 2, 7])
senders = st.sampled_from([GCS, GCS, GCS, OTHER])


@st.composite
def mission_item_message(draw: Any) -> Any:
    seq, frame, command, p1, p2 = (
        draw(seqs),
        draw(frames),
        draw(commands),
        draw(params),
        draw(params),
    )
    lat, lon, z = draw(coords), draw(coords), draw(st.one_of(params, st.just(20.0)))
    mission_type = draw(types)
    if draw(st.booleans()):
        return M.MAVLink_mission_item_message(
            1,
            1,
            seq,
            frame,
            command,
            draw(st.integers(0, 1)),
            1,
            p1,
            p2,
            0.0,
            NAN,
            lat,
            lon,
            z,
            mission_type,
        )
    x = 0 if math.isnan(lat) else round(lat * 1e7)
    y = 0 if math.isnan(lon) else round(lon * 1e7)
    return M.MAVLink_mission_item_int_message(
        1,
        1,
        seq,
        frame,
        command,
        draw(st.integers(0, 1)),
        1,
        p1,
        p2,
        0.0,
        NAN,
        x,
        y,
        z,
        mission_type,
    )


protocol_message = st.one_of(
    st.builds(lambda n, t: M.MAVLink_mission_count_message(1, 1, n, t), st.integers(0, 6), types),
    mission_item_message(),
    st.builds(lambda s, t: M.MAVLink_mission_request_int_message(1, 1, s, t), seqs, types),
    st.builds(lambda s, t: M.MAVLink_mission_request_message(1, 1, s, t), seqs, types),
    st.builds(lambda t: M.MAVLink_mission_request_list_message(1, 1, t), types),
    st.builds(lambda a, t: M.MAVLink_mission_ack_message(1, 1, a, t), st.integers(0, 15), types),
    st.builds(
        lambda t: M.MAVLink_mission_clear_all_message(1, 1, t), st.sampled_from([0, 1, 2, 255, 9])
    ),
    st.builds(lambda s: M.MAVLink_mission_set_current_message(1, 1, s), seqs),
)
steps = st.lists(st.tuples(protocol_message, senders, st.floats(0.0, 2.0)), max_size=40)


def check_consistent(proto: MissionProtocol) -> None:
    assert proto.state in State
    for mission_type, plan in proto.plans.items():
        assert plan.count <= MAX_ITEMS[mission_type]
        assert [it.seq for it in plan.items] == list(range(plan.count))
        assert all(
            check_item(it, mission_type, plan.count) == M.MAV_MISSION_ACCEPTED for it in plan.items
        )
        assert (plan.count == 0 and plan.current == 0) or 0 <= plan.current < plan.count
    if proto.state is State.RECEIVING:
        assert len(proto._received) == proto.transfer_seq < proto.transfer_count
    else:
        assert proto._received == []
    if proto.state is State.SENDING:
        assert proto.transfer_seq <= proto.transfer_count == proto.plans[proto.transfer_type].count


@settings(max_examples=300, deadline=None)
@given(steps)
def test_any_message_sequence_leaves_the_protocol_consistent(sequence):
    proto = MissionProtocol(sysid=1)
    packer = M.MAVLink(None, 1, 1)
    now = 0.0
    for msg, sender, dt in sequence:
        now += dt
        before = dict(proto.plans)
        out = proto.handle(msg, sender, now) + proto.tick(now)
        replaced = {o.mission_type for o in out if isinstance(o, MissionReplaced)}
        for mission_type, plan in proto.plans.items():
            if mission_type not in replaced:
                assert plan.items == before[mission_type].items  # stored plans change only whole
        for o in out:
            if hasattr(o, "pack"):
                o.pack(packer)  # every answer is a well-formed message
                target = (getattr(o, "target_system", None), getattr(o, "target_component", None))
                assert target in ((None, None), GCS, OTHER)
        check_consistent(proto)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-89, 89), st.floats(-179, 179), st.floats(0, 500)),
        min_size=1,
        max_size=12,
    ),
    st.lists(st.tuples(protocol_message, st.just(OTHER), st.just(0.0)), max_size=8),
)
def test_a_valid_upload_survives_a_meddling_second_partner_and_downloads_intact(points, noise):
    proto = MissionProtocol(sysid=1)
    items = [item(k, lat=lat, lon=lon, z=z) for k, (lat, lon, z) in enumerate(points)]
    out = proto.handle(M.MAVLink_mission_count_message(1, 1, len(items), 0), GCS, 0.0)
    for k, it in enumerate(items):
        if k < len(noise):
            proto.handle(noise[k][0], OTHER, 0.0)  # whatever the other partner sends
        out = proto.handle(it, GCS, 0.0)
    (ack,) = messages(out, "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ACCEPTED and (ack.target_system, ack.target_component) == GCS
    assert [(i.x, i.y, i.z) for i in proto.mission.items] == [
        (it.x * 1e-7, it.y * 1e-7, it.z) for it in items
    ]
