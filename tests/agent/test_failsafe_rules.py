"""The failsafe verdicts: the recommended set passes, each setting that fights a companion-led
mission is refused naming the parameter, values PX4 does not name are refused whatever the
autopilot stored, and the recommended file is one a PX4 (the stub's parameter set) loads."""

from __future__ import annotations

import pytest

from agent.failsafe_rules import (
    FAILSAFE_PARAMS,
    RECOMMENDED,
    MissionContext,
    assess,
    params_file,
    refusal_text,
)
from agent.testing import FAKE_PARAMS
from mavlink_sim.params import ParamStore, read_param_file
from tests.support import REPO_ROOT

WITH_FENCE = MissionContext(fence=True, farthest_m=300.0, highest_m=32.5)


def verdicts(changes: dict[str, float | None], ctx: MissionContext = WITH_FENCE
             ) -> dict[str, str]:
    values: dict[str, float | None] = {**FAKE_PARAMS, **changes}
    return {f.name: f.verdict for f in assess(values, ctx)}


def test_the_recommended_set_is_all_ok_and_every_parameter_is_judged() -> None:
    findings = assess(FAKE_PARAMS, WITH_FENCE)
    assert [f.name for f in findings] == list(FAILSAFE_PARAMS)
    assert {f.verdict for f in findings} == {"ok"}
    assert refusal_text(findings) == ""


@pytest.mark.parametrize(("name", "value"), [
    ("NAV_DLL_ACT", 0), ("NAV_DLL_ACT", 5), ("NAV_DLL_ACT", 6), ("NAV_DLL_ACT", 4),
    ("COM_DL_LOSS_T", 2), ("GF_ACTION", 0), ("GF_ACTION", 1), ("GF_ACTION", 7),
    ("NAV_RCL_ACT", 6), ("COM_RCL_EXCEPT", 99), ("COM_LOW_BAT_ACT", 1),
    ("GF_MAX_HOR_DIST", 200.0), ("GF_MAX_VER_DIST", 30.0), ("COM_FAIL_ACT_T", 60.0),
])
def test_a_setting_that_fights_the_agent_is_refused_by_name(name: str, value: float) -> None:
    findings = assess({**FAKE_PARAMS, name: value}, WITH_FENCE)
    refused = [f for f in findings if f.verdict == "refuse"]
    assert [f.name for f in refused] == [name]
    assert refusal_text(findings).startswith(f"{name} = {value:g}: refuse (")


@pytest.mark.parametrize(("name", "value"), [
    ("NAV_DLL_ACT", 1), ("COM_DL_LOSS_T", 6), ("COM_DL_LOSS_T", 120), ("GF_ACTION", 2),
    ("GF_ACTION", 4), ("COM_RCL_EXCEPT", 0), ("COM_LOW_BAT_ACT", 0), ("RTL_RETURN_ALT", 150.0),
    ("COM_OBL_RC_ACT", 6), ("COM_FAIL_ACT_T", 15.0),
])
def test_a_flyable_but_unrecommended_setting_is_a_warning(name: str, value: float) -> None:
    assert verdicts({name: value})[name] == "warn"


def test_the_geofence_action_matters_only_when_a_fence_is_up() -> None:
    assert verdicts({"GF_ACTION": 0}, MissionContext())["GF_ACTION"] == "ok"
    assert verdicts({"GF_ACTION": 0}, WITH_FENCE)["GF_ACTION"] == "refuse"


def test_parameters_not_read_refuse_only_those_the_mission_depends_on() -> None:
    got = verdicts({"NAV_DLL_ACT": None, "RTL_RETURN_ALT": None})
    assert (got["NAV_DLL_ACT"], got["RTL_RETURN_ALT"]) == ("refuse", "warn")


def test_an_accepted_parameter_is_a_warning_with_the_reason_kept() -> None:
    ctx = MissionContext(fence=True, accepted=("GF_ACTION",))
    finding = next(f for f in assess({**FAKE_PARAMS, "GF_ACTION": 0}, ctx)
                   if f.name == "GF_ACTION")
    assert finding.verdict == "warn" and "accepted by [preflight] accept" in finding.why


def test_the_recommended_file_loads_on_a_px4_and_sets_every_recommended_value() -> None:
    loaded = read_param_file(params_file(), "recommended")
    assert loaded == {name: float(value) for name, value in RECOMMENDED.items()}
    ParamStore(loaded)  # every value is one PX4 v1.16 accepts


def test_the_documented_parameter_file_is_the_recommended_set() -> None:
    documented = REPO_ROOT / "deploy" / "examples" / "px4-failsafe.params"
    assert documented.read_text() == params_file()
