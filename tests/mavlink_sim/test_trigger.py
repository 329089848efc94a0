"""PX4's camera trigger as a pure state machine: shots by distance along any track, pauses,
the time mode, and bounded work per step (property tests)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_sim.dialect import mavlink as M
from mavlink_sim.params import ParamStore
from mavlink_sim.trigger import MAX_TRIGGERS_PER_STEP, CameraTrigger

STEP_S = 0.1
DIST = M.MAV_CMD_DO_SET_CAM_TRIGG_DIST


def fly(trigger: CameraTrigger, heading: float, speed: float, steps: int) -> list[tuple]:
    """Shot points of a straight flight from the origin."""
    shots = []
    vn, ve = speed * math.cos(heading), speed * math.sin(heading)
    for k in range(steps):
        a = (vn * STEP_S * k, ve * STEP_S * k)
        b = (vn * STEP_S * (k + 1), ve * STEP_S * (k + 1))
        for s in trigger.update(a, b, k * STEP_S, (k + 1) * STEP_S):
            shots.append((a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])))
    return shots


@settings(max_examples=40, deadline=None)
@given(
    heading=st.floats(0, 2 * math.pi),
    speed=st.floats(0.5, 20.0),
    distance=st.floats(0.5, 30.0),
    steps=st.integers(1, 200),
)
def test_shots_fall_every_trigger_distance_along_a_straight_track(heading, speed, distance, steps):
    trigger = CameraTrigger(ParamStore())
    assert trigger.command(DIST, distance, 0, 0, 0)
    shots = fly(trigger, heading, speed, steps)
    flown = speed * STEP_S * steps
    assert len(shots) == math.floor(flown / distance + 1e-9) + 1
    for p, q in itertools.pairwise(shots):
        assert math.hypot(q[0] - p[0], q[1] - p[1]) == pytest.approx(distance)


def test_distance_zero_pauses_and_a_new_distance_restarts_with_a_shot_at_once():
    trigger = CameraTrigger(ParamStore())
    trigger.command(DIST, 10.0, 0, 0, 0)
    assert len(fly(trigger, 0.0, 5.0, 40)) == 3  # 0, 10, 20 m
    trigger.command(DIST, 0.0, 0, 0, 0)
    assert fly(trigger, 0.0, 5.0, 40) == []
    trigger.command(DIST, 10.0, 0, 0, 0)
    assert fly(trigger, 0.0, 5.0, 1) == [(0.0, 0.0)]
    trigger.command(DIST, -1.0, 0, 0, 0)
    assert not trigger.enabled
    assert trigger.params["TRIG_DISTANCE"] == 10.0  # kept, as PX4 writes it


def test_time_mode_shoots_every_trig_interval_once_enabled():
    params = ParamStore({"TRIG_MODE": 1, "TRIG_INTERVAL": 250.0})
    trigger = CameraTrigger(params)
    assert trigger.update((0, 0), (0, 0), 0.0, 1.0) == []  # on command only
    trigger.command(M.MAV_CMD_DO_TRIGGER_CONTROL, 1, 0, 0, 0)
    assert len(trigger.update((0, 0), (0, 0), 0.0, 1.0)) == 5  # 0, .25, .5, .75, 1.0


def test_work_per_step_is_bounded_whatever_the_speed_and_distance():
    trigger = CameraTrigger(ParamStore())
    trigger.command(DIST, 0.1, 0, 0, 0)  # the smallest distance
    shots = trigger.update((0.0, 0.0), (1e6, 0.0), 0.0, STEP_S)
    assert len(shots) == MAX_TRIGGERS_PER_STEP and trigger.dropped > 0
