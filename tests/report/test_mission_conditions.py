"""The site conditions an operator starts a mission with reach the report from the capture
folders alone: each drone writes the mission's record beside its captures, the report reads
it, and a value given to the report replaces the recorded one."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agent.capture.store import MISSION_FILE, CaptureStore
from agent.kb.conditions import SiteConditions
from agent.kb.facts import MissionSpec, Target
from ground.report import Conditions, write_report
from pvswarm.cmd_mission import condition_warnings, site_conditions
from tests.report.helpers import frame_for, sidecar_doc


def store_one_capture(root: Path, spec: MissionSpec) -> None:
    store = CaptureStore(root / "d1")
    store.know_mission(spec)
    meta = sidecar_doc(mission_id=spec.mission_id)
    del meta["file"]
    store.save(spec.mission_id, meta["capture_id"], frame_for("thermal", 0), meta)


def spec_with(conditions: SiteConditions) -> MissionSpec:
    return MissionSpec.create("fleet", "site A", 1.0, 30.0, (Target("P1", 47.3769, 8.5417),),
                              conditions=conditions)


def test_the_missions_conditions_are_written_in_the_report(tmp_path: Path) -> None:
    spec = spec_with(SiteConditions(450.0, 21.5, 3.0))
    store_one_capture(tmp_path / "captures", spec)
    record = json.loads((tmp_path / "captures" / "d1" / spec.mission_id / MISSION_FILE)
                        .read_text())
    assert record["conditions"]["irradiance_w_m2"] == 450.0
    report = write_report(tmp_path / "captures", tmp_path / "report", draw_map=False)
    assert report.summary["conditions"] == {"irradiance_w_m2": 450.0, "ambient_temp_c": 21.5,
                                            "wind_m_s": 3.0}
    assert report.summary["problems"] == []
    assert any("below 600 W/m²" in w for w in report.summary["warnings"])
    text = (tmp_path / "report" / "report.txt").read_text()
    assert "irradiance: 450 W/m²" in text and "wind: 3 m/s" in text

    measured = write_report(tmp_path / "captures", tmp_path / "report2", draw_map=False,
                            conditions=Conditions(irradiance_w_m2=700.0))
    assert measured.summary["conditions"]["irradiance_w_m2"] == 700.0
    assert measured.summary["conditions"]["ambient_temp_c"] == 21.5


def test_mission_start_takes_or_asks_for_the_conditions_and_warns_under_600() -> None:
    answers = iter(["21", ""])
    got = site_conditions(550.0, None, None, lambda _prompt: next(answers))
    assert got == SiteConditions(550.0, 21.0, None)
    assert "will not meet IEC TS 62446-3" in condition_warnings(got)[0]
    assert condition_warnings(site_conditions(800.0, None, None)) == []
    with pytest.raises(ValueError, match="irradiance_w_m2"):
        site_conditions(5000.0, None, None)
    with pytest.raises(ValueError, match="'warm' is not a number"):
        site_conditions(None, None, None, lambda _prompt: "warm")
