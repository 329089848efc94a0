"""The sans-IO core without sockets: modes, kinematics, battery, streams, faults, timers."""

from __future__ import annotations

import math

import pytest

from mavlink_sim import geo
from mavlink_sim.autopilot import send_rate_hz
from mavlink_sim.battery import Battery, ChargeState, Thresholds, cell_ocv
from mavlink_sim.dialect import mavlink as M
from mavlink_sim.faults import FaultSpec, parse_fault
from mavlink_sim.kinematics import Limits, PointMass
from mavlink_sim.modes import FlightMode
from mavlink_sim.runner import DEFAULT_HOME
from mavlink_sim.streams import PX4_RATES_HZ, StreamSchedule, wall_rate
from tests.mavlink_sim.support import Sim

NAN = math.nan


def test_heartbeat_custom_mode_encodes_main_and_sub_mode_as_px4():
    # The values PX4 v1.16 sent in the recorded SITL session.
    assert FlightMode.HOLD.custom_mode == 0x03040000
    assert FlightMode.TAKEOFF.custom_mode == 0x02040000
    assert FlightMode.MISSION.custom_mode == 0x04040000
    assert FlightMode.LAND.custom_mode == 0x06040000
    assert FlightMode.RTL.custom_mode == 0x05040000


def test_heartbeat_carries_armed_flag_and_active_state_once_armed():
    sim = Sim()
    hb = sim.ap.telemetry.heartbeat(sim.now())
    assert (hb.type, hb.autopilot, hb.base_mode, hb.system_status) == (2, 12, 0x1D, 3)
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    hb = sim.ap.telemetry.heartbeat(sim.now())
    assert (hb.base_mode, hb.system_status) == (0x9D, 4)


def test_point_mass_reaches_its_setpoint_within_limits_without_overshoot():
    body = PointMass()
    limits = Limits(speed_h=8.0, speed_up=3.0, speed_down=1.5)
    farthest, fastest = 0.0, 0.0
    for _ in range(400):
        body.step_toward(100.0, 0.0, 30.0, limits, 0.1)
        farthest, fastest = max(farthest, body.north), max(fastest, body.h_speed)
    assert (body.north, body.east, body.alt) == (100.0, 0.0, 30.0)
    assert farthest <= 100.0 and fastest <= 8.0 + 1e-9


def test_battery_drains_by_load_and_voltage_follows_the_lipo_curve():
    battery = Battery()
    full_v = battery.voltage
    battery.drain(60.0, battery.load_current(armed=True, in_air=True, h_speed=0.0, climb_rate=0.0))
    assert battery.remaining == pytest.approx(1 - 11.5 * 60 / 3.6 / 5000)
    assert battery.voltage < full_v
    assert cell_ocv(1.0) == 4.05 and cell_ocv(0.0) == 3.5
    battery.set_remaining(0.10)
    assert battery.charge_state(Thresholds()) is ChargeState.LOW


@pytest.mark.parametrize(
    ("base", "speedup", "wall"),
    [
        (50.0, 20.0, 50.0),
        (100.0, 10.0, 100.0),
        (1.0, 1.0, 1.0),
        (1.0, 10.0, 10.0),
        (1.0, 50.0, 20.0),
        (5.0, 10.0, 20.0),
        (0.5, 20.0, 10.0),
    ],
)
def test_slow_streams_speed_up_with_the_simulation_up_to_20_hz_fast_ones_keep_px4_rate(
    base, speedup, wall
):
    assert wall_rate(base, speedup) == wall


def test_stream_schedule_honours_set_message_interval():
    schedule = StreamSchedule(PX4_RATES_HZ, speedup=1.0)
    hud = M.MAVLINK_MSG_ID_VFR_HUD
    assert schedule.set_interval(hud, -1, 0.0)
    assert all(hud not in schedule.due(t / 100) for t in range(200))
    assert schedule.set_interval(hud, 500_000, 2.0)  # 2 Hz
    assert sum(hud in schedule.due(2.0 + t / 100) for t in range(100)) == 2
    assert not schedule.set_interval(hud, -5, 3.0) and not schedule.set_interval(9999, 1000, 3.0)


@pytest.mark.parametrize(
    ("text", "spec"),
    [
        ("crash", FaultSpec("crash")),
        ("battery:30@t=20", FaultSpec("battery", 30.0, "t", 20.0)),
        ("i2:link-loss:4.5", FaultSpec("link-loss", 4.5, instance=2)),
        ("gps-loss", FaultSpec("gps-loss")),
        ("gps-loss:12@airborne=5", FaultSpec("gps-loss", 12.0, "airborne", 5.0)),
        ("reject:3", FaultSpec("reject", 3.0)),
        ("motor-failure@t=0", FaultSpec("motor-failure", None, "t", 0.0)),
    ],
)
def test_fault_plan_syntax(text, spec):
    assert parse_fault(text) == spec
    assert parse_fault(spec.describe()) == spec


@pytest.mark.parametrize(
    "text",
    [
        "",
        "crash:1",
        "battery",
        "battery:-1",
        "reject:0",
        "link-loss:0",
        "gps-loss:x",
        "crash@when=3",
        "crash@t=-1",
        "i:crash",
        "motor",
    ],
)
def test_bad_fault_specs_are_refused_with_the_reason(text):
    with pytest.raises(ValueError, match="bad fault"):
        parse_fault(text)


def test_preflight_auto_disarm_waits_link_time_not_simulated_time():
    sim = Sim(speedup=50.0)
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.run(5.0)  # 250 simulated seconds, but only 5 s for the ground station to act
    assert sim.ap.vehicle.armed
    sim.run(5.5)
    assert not sim.ap.vehicle.armed
    assert "Disarmed by auto preflight disarming" in sim.texts()


def test_landing_auto_disarms_after_com_disarm_land_simulated_seconds():
    sim = Sim(speedup=10.0)
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_NAV_TAKEOFF)
    sim.run(2.0)
    sim.command(M.MAV_CMD_NAV_LAND)
    sim.run(3.0)
    texts = sim.texts()
    assert texts.index("Landing detected") < texts.index("Disarmed by landing")
    assert sim.ap.navigator.mode is FlightMode.HOLD  # PX4 falls back to HOLD once disarmed


def test_datalink_loss_holds_com_fail_act_t_then_takes_nav_dll_act_after_com_dl_loss_t():
    sim = Sim(speedup=10.0, params={"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5})
    sim.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_NAV_TAKEOFF)
    sim.run(4.5)
    assert sim.ap.navigator.mode is FlightMode.TAKEOFF
    sim.run(0.6)  # link time: the loss is judged on the wall clock
    assert sim.ap.navigator.mode is FlightMode.HOLD
    assert "Failsafe activated: entering Hold for 5 seconds" in sim.texts()
    sim.run(0.5)  # COM_FAIL_ACT_T is 5 simulated seconds, 0.5 s at speedup 10
    assert sim.ap.navigator.mode is FlightMode.RTL
    assert "Connection to ground station lost" in sim.texts()


def test_mission_item_reached_is_repeated_at_the_mission_current_rate_ten_times():
    sim = Sim(speedup=10.0)
    lat, lon = geo.offset(DEFAULT_HOME.lat, DEFAULT_HOME.lon, 20.0, 0.0)
    for msg in (
        M.MAVLink_mission_count_message(1, 1, 1, 0),
        M.MAVLink_mission_item_int_message(
            1, 1, 0, 6, 16, 1, 1, 0, 2, 0, NAN, round(lat * 1e7), round(lon * 1e7), 10.0, 0
        ),
    ):
        sim.send(msg)
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_MISSION_START, 0, 0)
    sim.run(10.0)
    reached = [m.seq for m in sim.sent if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [0] * 11  # once when reached, then PX4's ten repeats
    assert "Mission finished, loitering" in sim.texts()


def test_do_jump_repeats_its_target_the_given_number_of_times():
    sim = Sim(speedup=20.0)
    lat, lon = geo.offset(DEFAULT_HOME.lat, DEFAULT_HOME.lon, 10.0, 0.0)
    wp = [
        M.MAVLink_mission_item_int_message(
            1, 1, s, 6, 16, 0, 1, 0, 2, 0, NAN, round(la * 1e7), round(lo * 1e7), 10.0, 0
        )
        for s, (la, lo) in enumerate([(lat, lon), (DEFAULT_HOME.lat, DEFAULT_HOME.lon)])
    ]
    jump = M.MAVLink_mission_item_int_message(
        1, 1, 2, 2, M.MAV_CMD_DO_JUMP, 0, 1, 0, 2, 0, 0, 0, 0, NAN, 0
    )
    sim.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    for msg in [*wp, jump]:
        sim.send(msg)
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_MISSION_START, 0, 0)
    sim.run(15.0)
    changes = [m.seq for m in sim.sent if m.get_type() == "MISSION_ITEM_REACHED"]
    assert [s for i, s in enumerate(changes) if i == 0 or s != changes[i - 1]] == [
        0,
        1,
        2,
        0,
        1,
        2,
        0,
        1,
        2,
    ]
    assert sim.ap.runner.finished


def test_a_crashed_vehicle_sends_nothing_and_ignores_commands():
    sim = Sim()
    sim.ap.inject(parse_fault("crash"), sim.now())
    assert sim.run(2.0) == []
    assert sim.send(M.MAVLink_command_long_message(1, 1, 400, 0, 1, *[NAN] * 6)) == []


def test_link_loss_drops_traffic_both_ways_for_wall_seconds_only():
    sim = Sim(speedup=20.0)
    sim.ap.inject(parse_fault("link-loss:2"), sim.now())
    assert sim.run(1.9) == []
    assert sim.send(M.MAVLink_command_long_message(1, 1, 400, 0, 1, *[NAN] * 6)) == []
    assert not sim.ap.vehicle.armed
    assert sim.run(0.2)  # back after two link seconds (40 simulated ones)


def test_the_light_profile_keeps_its_fast_streams_at_10_hz_under_a_speed_up():
    sim = Sim(speedup=2.0, profile="light")
    sim.run(1.0, step=0.01)
    sent = sim.run(4.0, step=0.01)
    per_s = {name: sum(m.get_type() == name for m in sent) / 4.0
             for name in ("GLOBAL_POSITION_INT", "ATTITUDE_QUATERNION", "SYS_STATUS")}
    assert per_s == pytest.approx({"GLOBAL_POSITION_INT": 10.0, "ATTITUDE_QUATERNION": 10.0,
                                   "SYS_STATUS": 10.0}, abs=0.5)  # 5 Hz, twice as often
    assert len(sent) / 4.0 == pytest.approx(send_rate_hz("light", 2.0), rel=0.05)


def test_the_nominal_send_rate_is_what_a_hovering_vehicle_sends():
    for speedup in (1.0, 20.0):
        sim = Sim(speedup=speedup)
        sim.run(1.0, step=0.01)  # ticks at 100 Hz, as the runner does for PX4's rates
        sent = len(sim.run(2.0, step=0.01)) / 2.0
        assert sent == pytest.approx(send_rate_hz("px4", speedup), rel=0.03)
