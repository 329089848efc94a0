"""The sim's heading figures from flown tracks: the worst sample per pass, against its heading;
rows off a pass, without a heading, or of an older track without the work column count not."""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.kb.state import MissionState
from fleetsim.heading import heading_keys
from tests.agent.plans import coverage_mission, small_plan

PLAN = small_plan(rows=3)


def test_each_pass_gets_its_worst_heading_error_from_the_tracks(tmp_path: Path) -> None:
    state = MissionState(coverage_mission(PLAN))
    first, second = PLAN.passes
    one, two, old = tmp_path / "1.csv", tmp_path / "2.csv", tmp_path / "old.csv"
    header = "time,lat,lon,rel_alt_m,in_air,heading_deg,work\n"
    h1, h2 = first.heading_deg, second.heading_deg
    one.write_text(header + f"1,0,0,20,1,{h1 + 1.5},{first.id}\n1,0,0,20,1,{h1 - 3},{first.id}\n"
                   f"1,0,0,20,1,{(h1 + 170) % 360},\n1,0,0,20,1,,{first.id}\n")
    two.write_text(header + f"1,0,0,20,1,{(h2 + 359) % 360},{second.id}\n"
                   "1,0,0,20,1,10,B9-L9-P9\n")
    old.write_text("time,lat,lon,rel_alt_m,in_air,heading_deg\n1,0,0,20,1,0\n")
    keys = heading_keys([one, two, old, tmp_path / "absent.csv"], state)
    assert keys["pass_heading_error_deg"] == {first.id: pytest.approx(3.0),
                                              second.id: pytest.approx(1.0)}
    assert keys["pass_heading_error_deg_max"] == pytest.approx(3.0)
    assert keys["pass_heading_samples"] == 3
    assert heading_keys([old], state)["pass_heading_error_deg_max"] is None
