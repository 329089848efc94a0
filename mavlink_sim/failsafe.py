"""PX4's failsafe reactions: which action a failsafe parameter names, and how it is taken
(sans-IO, driven by the commander with simulated time).

NAV_DLL_ACT (data-link loss): 0 none, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm.
GF_ACTION (geofence breach): 0 none, 1 warning, 2 Hold, 3 Return, 4 Terminate, 5 Land.
As in PX4's failsafe framework, a Return or Land is delayed by COM_FAIL_ACT_T seconds in
Hold ("Failsafe activated: entering Hold for 5 seconds") so an operator can react; a mode
change made in that time cancels it. Return while already returning, or Return while
landing, is only a warning. Terminate and Disarm stop the motors where the vehicle is.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from mavlink_sim.events import CRITICAL, WARNING, Event, StatusText
from mavlink_sim.modes import FlightMode
from mavlink_sim.navigator import Navigator


class Action(enum.Enum):
    NONE = "none"
    WARN = "warning"
    HOLD = "Hold"
    RTL = "Return"
    LAND = "Land"
    TERMINATE = "Terminate"
    DISARM = "Disarm"


DATALINK_ACTIONS = {
    0: Action.NONE,
    1: Action.HOLD,
    2: Action.RTL,
    3: Action.LAND,
    5: Action.TERMINATE,
    6: Action.DISARM,
}
GEOFENCE_ACTIONS = {
    0: Action.NONE,
    1: Action.WARN,
    2: Action.HOLD,
    3: Action.RTL,
    4: Action.TERMINATE,
    5: Action.LAND,
}
MODES = {Action.HOLD: FlightMode.HOLD, Action.RTL: FlightMode.RTL, Action.LAND: FlightMode.LAND}
DELAYED = {Action.RTL, Action.LAND}
MIN_DELAY_S = 0.1


@dataclass
class _Pending:
    action: Action
    cause: str
    left_s: float


class Failsafe:
    """Takes failsafe actions on the navigator; stopping the motors is left to the commander."""

    def __init__(self, navigator: Navigator) -> None:
        self.navigator = navigator
        self._pending: _Pending | None = None

    @property
    def pending(self) -> Action | None:
        return self._pending.action if self._pending else None

    def react(self, action: Action, cause: str, delay_s: float) -> tuple[list[Event], bool]:
        """Start `action` for `cause`; (events, whether the motors must be stopped now)."""
        mode = self.navigator.mode
        if action is Action.NONE:
            return [], False
        if action is Action.WARN or (
            action is Action.RTL and mode in (FlightMode.RTL, FlightMode.LAND)
        ):
            return [StatusText(WARNING, f"Failsafe warning: {cause}")], False
        if action in (Action.TERMINATE, Action.DISARM):
            self._pending = None
            return [StatusText(CRITICAL, f"Failsafe activated: {cause}, {action.value}")], True
        if action in DELAYED and delay_s > MIN_DELAY_S and mode is not MODES[action]:
            self._pending = _Pending(action, cause, delay_s)
            events: list[Event] = [
                StatusText(CRITICAL, f"Failsafe activated: entering Hold for {delay_s:.0f} seconds")
            ]
            return events + self.navigator.force(FlightMode.HOLD), False
        return self._take(action, cause), False

    def update(self, dt: float) -> list[Event]:
        """Count a delayed action down and take it when its time has come."""
        pending = self._pending
        if pending is None:
            return []
        pending.left_s -= dt
        if pending.left_s > 0.0:
            return []
        return self._take(pending.action, pending.cause)

    def cancel(self) -> None:
        """An operator's mode change: a delayed action is dropped, as PX4's takeover does."""
        self._pending = None

    def _take(self, action: Action, cause: str) -> list[Event]:
        self._pending = None
        mode = MODES[action]
        return [
            StatusText(CRITICAL, f"Failsafe activated: {cause}, {action.value}"),
            *self.navigator.force(mode),
        ]
