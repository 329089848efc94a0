"""Coverage plans flown by the simulated fleet: what a plant costs in the air as flown.

For the example plants (`pvswarm plant example fixed-tilt|tracker`) planned at 3 cm/px with
`thermal-640`, a 4-drone `pvswarm sim` (real stubs, agents, MAVSDK, Zenoh and scoring) flies
the plan fault-free and with a kill and a blur, and prints per hectare of plant (the
tables' convex hull): accepted captures, the fleet's flight time (every drone's airborne
time added) and the mission time, against the planned figures of `bench_coverage` (one drone,
the planned passes and nearest-end transits, computed in the same run) as the baseline;
coverage, worst GSD and the re-flown work. Then what the auction promised each drone for its
first route (metres at the one speed a participant states, the way home included) against
the executor's own route-time model and the drone's time in the air, for the fault-free run.

`python -m bench bench_coverage_flight`; `PVSWARM_BENCH_QUICK=1` flies only the fixed-tilt
plant, fault-free. The speed-up is what this 2-core machine holds for 4 drones' camera
rendering (`SPEEDUP`).
"""

from __future__ import annotations

import asyncio
import csv
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from agent import policy
from agent.kb.facts import Facts
from agent.kb.state import MissionState
from agent.logs import configure_logging
from agent.work import route_seconds, work_items
from auction.geo import LocalFrame
from auction.passes import flown_path
from bench.bench_coverage import CRUISE_M_S, SETTINGS, THERMAL, _coverage_model, _plant_ha
from fleetsim.faults import DroneFault
from fleetsim.fleet import AgentSettings
from fleetsim.report import write_report
from fleetsim.runner import MAX_ATTEMPTS, SimOptions, SimRun, run_simulation
from ground.mission_plan import coverage_work
from survey.files import read_plant, write_json
from survey.planner import plan_coverage
from survey.synth import fixed_tilt_plant, tracker_plant

QUICK = bool(os.environ.get("PVSWARM_BENCH_QUICK"))
DRONES = 4
SPEEDUP = 5.0
TIMEOUT_S = 1800.0
FAULTS = (DroneFault("kill", "2", 0.4), DroneFault("blur", "3", 0.3))


def airborne_s(run: SimRun) -> dict[str, float]:
    """Simulated seconds each drone was in the air (from its flown track)."""
    out = {}
    for drone_id, drone in run.fleet.drones.items():
        times = []
        path = drone.folder / "track.csv"
        if path.exists():
            with path.open(newline="") as handle:
                times = [float(r["time"]) for r in csv.DictReader(handle) if r["in_air"] == "1"]
        out[drone_id] = (max(times) - min(times)) * run.options.speedup if times else 0.0
    return out


def promises(run: SimRun) -> dict[str, tuple[float, float]]:
    """Per drone, for its first route: (seconds the auction's model gives it, seconds the
    executor's route model gives it), both from the launch point and back."""
    first = MissionState()  # the mission as the first auction saw it: nothing covered yet
    first.merge(Facts(run.spec.mission_id, spec=run.spec))
    settings = policy.PolicySettings(drone_id="1", speed_m_s=CRUISE_M_S)
    terms = policy.participant_terms(first, settings)
    start = (run.launch[0], run.launch[1], 0.0)
    frame = LocalFrame(*start)
    home = frame.to_enu([start[0]], [start[1]], [0.0])[0]
    out = {}
    for drone_id, route in run.planned_routes.items():
        items = work_items(first, route)
        points = flown_path(frame, start, items)
        metres = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))
                       + np.linalg.norm(home - points[-1]))
        flown = route_seconds(first, run.launch, route, run.launch, cruise_m_s=CRUISE_M_S,
                              hover_s=1.0)
        out[drone_id] = (metres / terms.speed_m_s, flown)
    return out


async def fly(name: str, doc: dict[str, Any], folder: Path,
              faults: tuple[DroneFault, ...]) -> None:
    path = folder / f"{name}-plant.geojson"
    write_json(path, doc)
    plant = read_plant(path)
    plan = plan_coverage(plant, THERMAL, SETTINGS)
    work = coverage_work(plan)
    ha = _plant_ha(plant)
    options = SimOptions(
        drones=DRONES, waypoints=work.targets, out=folder / f"{name}-{len(faults)}",
        speedup=SPEEDUP, altitude_m=plan.altitude_m, faults=faults, timeout_s=TIMEOUT_S,
        agents=AgentSettings(camera_model=plan.camera), name=name, coverage=work.coverage,
        plan=plan)
    run = await run_simulation(options)
    summary = write_report(run, plan=plan)
    air = airborne_s(run)
    captures, one_drone_s = _coverage_model(plan, plant)
    label = "kill 2@0.4, blur 3@0.3" if faults else "fault-free"
    print(f"  {name:10s} {ha:4.1f} ha, {label}: {summary['outcome']}, coverage "
          f"{summary.get('coverage_fraction')}, worst GSD {summary.get('gsd_cm_max')} cm/px, "
          f"{summary['waypoints_inspected']}/{summary['waypoints_total']} passes, "
          f"{summary.get('refly_flown', 0)} re-flown, wall {summary['wall_time_s']:.0f} s")
    flight = sum(air.values())
    print(f"  {'':10s} as flown: {summary.get('captures_accepted', 0) / ha:5.0f} accepted "
          f"captures/ha ({summary.get('captures_rejected', 0)} rejected), fleet flight time "
          f"{flight / 60 / ha:5.1f} min/ha, mission {summary['mission_time_s'] / 60 / ha:5.1f} "
          f"min/ha")
    print(f"  {'':10s} planned (baseline, one drone): {captures / ha:5.0f} captures/ha, "
          f"{one_drone_s / 60 / ha:5.1f} min/ha;  flown / planned: captures "
          f"{summary.get('captures_accepted', 0) / captures:4.2f}x, flight time "
          f"{flight / one_drone_s:4.2f}x")
    if not faults:
        for drone_id, (promised, modelled) in sorted(promises(run).items()):
            actual = air.get(drone_id, 0.0)
            print(f"  {'':10s} drone {drone_id}: auction promised {promised:6.0f} s, executor "
                  f"model {modelled:6.0f} s, in the air {actual:6.0f} s "
                  f"(promised / in the air {promised / actual if actual else float('nan'):4.2f})")
    failed = [s.waypoint_id for s in run.state.statuses(MAX_ATTEMPTS)  # type: ignore[union-attr]
              if s.state.value == "failed"]
    if failed:
        print(f"  {'':10s} failed passes: {len(failed)} ({summary.get('failed')})")


async def run_all() -> None:
    plants = [("fixed-tilt", fixed_tilt_plant())]
    if not QUICK:
        plants.append(("tracker", tracker_plant()))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, doc in plants:
            for faults in ((),) if QUICK else ((), FAULTS):
                await fly(name, doc, folder, faults)


def main() -> None:
    one, five, fifteen = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {one:.1f} / {five:.1f} / "
          f"{fifteen:.1f}; {DRONES} drones at speed-up {SPEEDUP:g}, {THERMAL.name} at "
          f"{SETTINGS.gsd_m * 100:g} cm/px")
    configure_logging("console", "ERROR")
    asyncio.run(run_all())


if __name__ == "__main__":
    main()
