"""The PX4 failsafe parameters a companion-led mission depends on, and when they would fight
the agent (sans-IO: values in, verdicts out).

The agent is the vehicle's only ground link (its MAVSDK counts as a ground station) and flies
it by repositioning in Hold. So the data-link-loss failsafe is what brings the drone home when
the agent dies; a geofence is only a fence if breaching it does something; and a failsafe
that returns the drone makes the agent hand its work to the fleet. Each parameter gets a
verdict: `ok`, `warn` (flyable, not what is recommended) or `refuse` (the agent does not
arm). Values are checked here, whatever the autopilot accepted: real PX4 stores any number.
`RECOMMENDED` is the documented set (`deploy/examples/px4-failsafe.params`).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass
from typing import Literal

Verdict = Literal["ok", "warn", "refuse"]
INT32, REAL32 = "int", "float"

FAILSAFE_PARAMS: dict[str, str] = {
    "NAV_DLL_ACT": INT32, "COM_DL_LOSS_T": INT32, "COM_FAIL_ACT_T": REAL32,
    "GF_ACTION": INT32, "GF_MAX_HOR_DIST": REAL32, "GF_MAX_VER_DIST": REAL32,
    "COM_OBL_RC_ACT": INT32, "COM_OF_LOSS_T": REAL32,
    "NAV_RCL_ACT": INT32, "COM_RCL_EXCEPT": INT32,
    "COM_LOW_BAT_ACT": INT32, "RTL_RETURN_ALT": REAL32,
}
"""What the pre-flight check reads, with the MAVLink type PX4 gives each."""

RECOMMENDED: dict[str, float] = {
    "NAV_DLL_ACT": 2,  # Return when the agent's link is gone
    "COM_DL_LOSS_T": 15,  # longer than an agent restart, short of a long hover
    "COM_FAIL_ACT_T": 5,
    "GF_ACTION": 3,  # Return on a fence breach (the agent hands its work off)
    "COM_OBL_RC_ACT": 3,
    "NAV_RCL_ACT": 2,
    "COM_RCL_EXCEPT": 2,  # bit 1: no RC-loss failsafe in Hold, the mode the agent flies in
    "COM_LOW_BAT_ACT": 3,  # Return at critical battery, land at emergency
}
"""The recommended failsafe set for a companion-led mission (README, "Failsafes")."""

DATALINK_ACTIONS = {0: "disabled", 1: "Hold", 2: "Return", 3: "Land", 5: "Terminate",
                    6: "Disarm"}
GEOFENCE_ACTIONS = {0: "none", 1: "warning", 2: "Hold", 3: "Return", 4: "Terminate",
                    5: "Land"}
OFFBOARD_LOSS_ACTIONS = {0: "Position", 1: "Altitude", 2: "Manual", 3: "Return", 4: "Land",
                         5: "Hold", 6: "Terminate", 7: "Disarm"}
LOW_BATTERY_ACTIONS = {0: "warning", 2: "Land", 3: "Return, then Land"}
RC_EXCEPT_HOLD = 1 << 1
RC_EXCEPT_MAX = 15
DL_LOSS_RANGE_S = (5.0, 300.0)
AGENT_RESTART_S = 10.0
"""How long the link may be silent while systemd restarts the agent (RestartSec 3 s, start-up
and MAVSDK's connection): a shorter COM_DL_LOSS_T turns every restart into a return."""
LONGEST_SILENCE_S = 60.0
"""Longer than this without its agent, a drone hovers where it was left for too long."""
LONGEST_FAILSAFE_DELAY_S = 10.0


@dataclass(frozen=True)
class MissionContext:
    """What a verdict depends on besides the values: whether a fence goes up with the
    mission, how far and how high the mission flies from home, the ceiling, and the
    parameters the integrator accepted as they are (`[preflight] accept`)."""

    fence: bool = False
    farthest_m: float = 0.0
    highest_m: float = 0.0
    ceiling_m: float = 120.0
    accepted: Collection[str] = ()


@dataclass(frozen=True)
class Finding:
    """One parameter: its value (None: not read), the verdict and why."""

    name: str
    value: float | None
    verdict: Verdict
    why: str

    def line(self) -> str:
        shown = "not read" if self.value is None else f"{self.value:g}"
        return f"{self.name} = {shown}: {self.verdict} ({self.why})"


def _named(value: float, names: Mapping[int, str]) -> str | None:
    return names.get(int(value)) if value == int(value) else None


def _nav_dll_act(v: float, _: MissionContext) -> tuple[Verdict, str]:
    action = _named(v, DATALINK_ACTIONS)
    if action is None:
        return "refuse", "not an action PX4 names (0, 1, 2, 3, 5, 6); set 2 (Return)"
    if action == "disabled":
        return "refuse", ("data-link-loss action disabled while the agent is the only link: "
                          "if the agent dies the drone hovers where it was sent until its "
                          "battery is flat; set 2 (Return) or 3 (Land)")
    if action in ("Terminate", "Disarm"):
        return "refuse", (f"{action}: an agent restart would stop the motors in the air; set "
                          "2 (Return) or 3 (Land)")
    if action == "Hold":
        return "warn", "Hold: without its agent the drone hovers until the battery failsafe"
    return "ok", f"{action} when the agent's link is lost"


def _com_dl_loss_t(v: float, _: MissionContext) -> tuple[Verdict, str]:
    low, high = DL_LOSS_RANGE_S
    if not low <= v <= high:
        return "refuse", f"outside PX4's {low:g}..{high:g} s"
    if v < AGENT_RESTART_S:
        return "warn", (f"{v:g} s is shorter than an agent restart (~{AGENT_RESTART_S:g} s): "
                        "a restart makes the drone return and hand its work off")
    if v > LONGEST_SILENCE_S:
        return "warn", f"a dead agent leaves the drone hovering {v:g} s before the failsafe"
    return "ok", f"{v:g} s of silence before the data-link failsafe"


def _com_fail_act_t(v: float, _: MissionContext) -> tuple[Verdict, str]:
    if not 0 <= v <= 25:
        return "refuse", "outside PX4's 0..25 s"
    if v > LONGEST_FAILSAFE_DELAY_S:
        return "warn", f"a failsafe holds {v:g} s before it returns or lands"
    return "ok", f"a failsafe holds {v:g} s first"


def _gf_action(v: float, ctx: MissionContext) -> tuple[Verdict, str]:
    action = _named(v, GEOFENCE_ACTIONS)
    if action is None:
        return "refuse", "not an action PX4 names (0..5); set 3 (Return)"
    if not ctx.fence:
        return "ok", f"{action} (the mission uploads no fence)"
    if action in ("none", "warning"):
        return "refuse", (f"{action} while a geofence is uploaded: no one watches a ground "
                          "station in a companion-led mission, the fence would not be "
                          "enforced; set 3 (Return) or 5 (Land)")
    if action == "Hold":
        return "warn", ("Hold at the fence while the agent sends the drone on: it hands its "
                        "work off only when the leg times out; 3 (Return) does at once")
    if action == "Terminate":
        return "warn", "a breach stops the motors over the plant"
    return "ok", f"{action} on a fence breach (the agent hands its work off)"


def _gf_max_hor_dist(v: float, ctx: MissionContext) -> tuple[Verdict, str]:
    if v < 0:
        return "refuse", "negative"
    if 0 < v < ctx.farthest_m:
        return "refuse", (f"the mission flies {ctx.farthest_m:.0f} m from home, beyond "
                          f"this {v:g} m limit")
    return "ok", "no horizontal limit" if v == 0 else f"{v:g} m from home"


def _gf_max_ver_dist(v: float, ctx: MissionContext) -> tuple[Verdict, str]:
    if v < 0:
        return "refuse", "negative"
    if 0 < v < ctx.highest_m:
        return "refuse", (f"the mission flies at {ctx.highest_m:g} m, above this {v:g} m "
                          "limit")
    return "ok", "no vertical limit" if v == 0 else f"{v:g} m above home"


def _com_obl_rc_act(v: float, _: MissionContext) -> tuple[Verdict, str]:
    action = _named(v, OFFBOARD_LOSS_ACTIONS)
    if action is None:
        return "refuse", "not an action PX4 names (0..7)"
    if action in ("Terminate", "Disarm"):
        return "warn", f"{action} on offboard loss (unused by the agent, dangerous if used)"
    return "ok", f"{action}; unused: the agent repositions in Hold, never in Offboard"


def _com_of_loss_t(v: float, _: MissionContext) -> tuple[Verdict, str]:
    if not 0 <= v <= 60:
        return "refuse", "outside PX4's 0..60 s"
    return "ok", "unused: the agent never flies Offboard"


def _nav_rcl_act(v: float, _: MissionContext) -> tuple[Verdict, str]:
    action = _named(v, DATALINK_ACTIONS)
    if action is None:
        return "refuse", "not an action PX4 names (0, 1, 2, 3, 5, 6)"
    if action in ("Terminate", "Disarm"):
        return "refuse", (f"{action} on RC loss: out of the pilot's range the motors stop; "
                          "set 2 (Return)")
    return "ok", f"{action} on RC loss"


def _com_rcl_except(v: float, _: MissionContext) -> tuple[Verdict, str]:
    if v != int(v) or not 0 <= v <= RC_EXCEPT_MAX:
        return "refuse", f"not a bit mask of 0..{RC_EXCEPT_MAX}"
    if not int(v) & RC_EXCEPT_HOLD:
        return "warn", ("an RC loss in Hold (no transmitter, or out of its range) takes "
                        "NAV_RCL_ACT mid-mission; bit 1 (2) lets the agent's data link decide")
    return "ok", "no RC-loss failsafe in Hold: the data link covers the mission"


def _com_low_bat_act(v: float, _: MissionContext) -> tuple[Verdict, str]:
    action = _named(v, LOW_BATTERY_ACTIONS)
    if action is None:
        return "refuse", "not an action PX4 names (0, 2, 3)"
    if action == "warning":
        return "warn", ("only a warning: if the agent cannot bring the drone home, nothing "
                        "will; set 3")
    return "ok", f"{action} at critical battery"


def _rtl_return_alt(v: float, ctx: MissionContext) -> tuple[Verdict, str]:
    if v < 0:
        return "refuse", "negative"
    if v > ctx.ceiling_m:
        return "warn", f"a return climbs to {v:g} m, above the {ctx.ceiling_m:g} m ceiling"
    return "ok", f"returns at {v:g} m"


RULES = {
    "NAV_DLL_ACT": _nav_dll_act, "COM_DL_LOSS_T": _com_dl_loss_t,
    "COM_FAIL_ACT_T": _com_fail_act_t, "GF_ACTION": _gf_action,
    "GF_MAX_HOR_DIST": _gf_max_hor_dist, "GF_MAX_VER_DIST": _gf_max_ver_dist,
    "COM_OBL_RC_ACT": _com_obl_rc_act, "COM_OF_LOSS_T": _com_of_loss_t,
    "NAV_RCL_ACT": _nav_rcl_act, "COM_RCL_EXCEPT": _com_rcl_except,
    "COM_LOW_BAT_ACT": _com_low_bat_act, "RTL_RETURN_ALT": _rtl_return_alt,
}
NEEDED = frozenset({"NAV_DLL_ACT", "COM_DL_LOSS_T", "GF_ACTION"})
"""Without these the check cannot say the mission is safe: not read is a refusal."""


def assess(values: Mapping[str, float | None], ctx: MissionContext) -> list[Finding]:
    """A verdict for every parameter of FAILSAFE_PARAMS (in that order)."""
    findings = []
    for name in FAILSAFE_PARAMS:
        value = values.get(name)
        if value is None or not math.isfinite(value):
            verdict: Verdict = "refuse" if name in NEEDED else "warn"
            findings.append(Finding(name, None, verdict, "not read from the autopilot"))
            continue
        verdict, why = RULES[name](float(value), ctx)
        if verdict == "refuse" and name in ctx.accepted:
            verdict, why = "warn", f"{why} (accepted by [preflight] accept)"
        findings.append(Finding(name, float(value), verdict, why))
    return findings


def refusals(findings: Iterable[Finding]) -> list[Finding]:
    return [f for f in findings if f.verdict == "refuse"]


def refusal_text(findings: Iterable[Finding]) -> str:
    """One line naming every refused parameter and why ('' when none is refused)."""
    return "; ".join(f.line() for f in refusals(findings))


def params_file(values: Mapping[str, float] = RECOMMENDED, sysid: int = 1) -> str:
    """`values` as a QGroundControl .params file (what `pvswarm stub-autopilot --params` and
    QGC's parameter editor load)."""
    mav_types = {INT32: 6, REAL32: 9}
    lines = ["# Onboard parameters for a companion-led pvswarm mission (PX4 v1.16)",
             "#", "# Vehicle-Id Component-Id Name Value Type"]
    for name, value in values.items():
        kind = FAILSAFE_PARAMS[name]
        shown = f"{int(value)}" if kind == INT32 else f"{float(value):.6f}"
        lines.append(f"{sysid}\t1\t{name}\t{shown}\t{mav_types[kind]}")
    return "\n".join(lines) + "\n"
