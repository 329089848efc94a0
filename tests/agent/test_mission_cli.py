"""The operator's commands against a running two-drone fleet: start, status, abort."""

from __future__ import annotations

import asyncio
import json
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from fleetsim.fleet import FleetOptions, SimFleet
from survey.files import write_plan
from tests.agent.plans import small_plan
from tests.support import eventually

pytestmark = pytest.mark.slow
HOME = (37.4410, -5.9880, 50.0)


@pytest.fixture
async def fleet(tmp_path: Path) -> AsyncIterator[tuple[SimFleet, Path]]:
    sim = SimFleet(tmp_path / "fleet", FleetOptions(drones=2, speedup=5.0, home=HOME))
    sim.write_configs()
    operator = tmp_path / "operator.toml"
    operator.write_text(
        f'fleet_id = "sim"\nfleet_secret_file = "{sim.secret_file}"\n[swarmlink]\n'
        f"connect = {json.dumps(sim.endpoints)}\n"
    )
    async with sim:
        await sim.start()
        ready = await eventually(lambda: all(
            "agent_ready" in (d.agent_log.read_text() if d.agent_log.exists() else "")
            for d in sim.drones.values()), 60)
        assert ready, "the agents did not come up"
        yield sim, operator


async def pvswarm(*args: str, limit_s: float = 60) -> tuple[int, str, str]:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "pvswarm", "--log-format", "json", *args,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
    )
    try:
        out, err = await asyncio.wait_for(proc.communicate(), limit_s)
    except TimeoutError:
        proc.kill()
        await proc.wait()
        raise
    assert proc.returncode is not None
    return proc.returncode, out.decode(), err.decode()


def plan_with_sites(tmp_path: Path) -> Path:
    """Six row points and two launch sites: the drones' own (drone 1's), and one 200 m north
    where drone 2 (standing beside drone 1) is due."""
    def point(lat: float, lon: float, **props: object) -> dict[str, object]:
        return {"type": "Feature", "properties": props,
                "geometry": {"type": "Point", "coordinates": [lon, lat]}}

    rows = [point(HOME[0] + 0.0002 * (i + 1), HOME[1] + 0.0001 * i, id=f"r{i}")
            for i in range(6)]
    sites = [point(HOME[0], HOME[1], role="launch", name="pad"),
             point(HOME[0] + 0.0018, HOME[1], role="launch", name="north")]
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": rows + sites}))
    return path


async def test_start_status_and_abort_a_mission(
    fleet: tuple[SimFleet, Path], tmp_path: Path,
) -> None:
    _, operator = fleet
    code, out, err = await pvswarm("mission", "start", str(plan_with_sites(tmp_path)),
                                   "--config", str(operator), "--wait", "30")
    assert code == 0, err[-2000:]
    assert "accepted by 2 drone(s)" in out
    assert "launch site pad (37.441000, -5.988000): drones 1" in out
    assert "warning: drone 2 stands 200 m from its launch site north" in out

    deadline = asyncio.get_running_loop().time() + 60
    while True:
        code, out, err = await pvswarm("mission", "status", "--json", "--config", str(operator))
        assert code == 0, err[-2000:]
        status = json.loads(out)
        flying = [d for d in status["drones"].values() if d["in_air"]]
        if flying or asyncio.get_running_loop().time() > deadline:
            break
    assert set(status["drones"]) == {"1", "2"}
    assert flying, status
    assert sum(status["waypoints"].values()) == 6

    code, out, err = await pvswarm("mission", "abort", "--config", str(operator), "--wait", "30")
    assert code == 0, err[-2000:]
    assert "abort of mission" in out

    coverage = small_plan(rows=3)  # a coverage plan replaces the mission: its passes are the work
    write_plan(tmp_path / "plan.geojson", coverage)
    code, out, err = await pvswarm("mission", "start", str(tmp_path / "plan.geojson"),
                                   "--config", str(operator), "--wait", "30")
    assert code == 0, err[-2000:]
    assert f"({len(coverage.passes)} passes)" in out and "accepted by 2 drone(s)" in out


async def test_a_bad_plan_sends_nothing(fleet: tuple[SimFleet, Path], tmp_path: Path) -> None:
    _, operator = fleet
    bad = tmp_path / "bad.csv"
    bad.write_text("id,lat,lon\nr1,37.44,-5.98\nr2,not-a-number,-5.98\n")
    code, _, err = await pvswarm("mission", "start", str(bad), "--config", str(operator))
    assert code == 2
    assert "line 3" in err and "nothing was sent" in err


async def test_no_config_is_a_clear_error(tmp_path: Path) -> None:
    code, _, err = await pvswarm("mission", "status", "--config", str(tmp_path / "none.toml"))
    assert code == 78 and "cannot read" in err  # EX_CONFIG, as the agent
