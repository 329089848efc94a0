"""One simulated mission: start the fleet, hand it the mission as an operator would, inject
the fault plan as each drone reaches its point (`fleetsim/schedule.py` says when,
`fleetsim/inject.py` does it), and wait until the fleet is done: every row (or pass)
inspected or failed, or the rest stranded (no live drone can take it; the drones say so in
their statuses), and every living drone on the ground.

On a coverage plan each drone's folder gets the plan's tables for its simulated camera to
draw (`SIM_PLANT_FILE`, a simulation-only file: the mission carries passes, never the
plant), every drone flies the plan's camera, and a drone's progress (when its faults fall
due) is counted in captures: shot, and still to shoot on its passes.

The launcher is only an operator and a fault injector: allocation, recovery and reporting
happen in the agents, exactly as in the field. Whatever goes wrong in the harness itself is
caught and written into the run (`error`), so a summary is always written.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import shutil
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import structlog

from agent import policy
from agent.capture.sources import write_sim_plant
from agent.config import load_operator_config
from agent.kb.facts import CoverageSpec, Facts, MissionSpec, Target
from agent.kb.safety import SafetyVolumes
from agent.kb.state import MissionState, WaypointState
from agent.link_stats import read_link_records
from agent.messages import DroneStatus, FactsReply, FactsUpdate
from agent.sorties import Forecast
from auction.geo import LocalFrame, south_west_corner
from fleetsim.crews import Crews
from fleetsim.faults import DroneFault, PartitionFault
from fleetsim.fleet import AgentSettings, FleetOptions, SimFleet
from fleetsim.forecast import predict
from fleetsim.inject import FaultEvent, FaultInjector, FaultSkipped
from fleetsim.pads import pads
from fleetsim.partition import PartitionSwitch
from fleetsim.recovery import RecoveryWatch
from fleetsim.schedule import DroneProgress, FaultSchedule, Skip
from fleetsim.sides import PartitionLedger
from fleetsim.startup import wait_for_fleet
from ground.operator_link import OperatorLink
from survey.launch_sites import LaunchSite, assign_drones, site_of
from survey.planner import CoveragePlan

log = structlog.get_logger(__name__)

POLL_S = 0.2
MAX_ATTEMPTS = 3
SETTLE_WAIT_S = 15.0
RESEND_MISSION_S = 2.0  # a drone still without the mission gets it again this often
LAUNCH_OFFSET_M = 15.0  # the fleet takes off this far south and west of the plant
DEFAULT_SITE_NAME = "launch"
HOME_ALT_M = 50.0  # the stubs' home altitude, m AMSL


@dataclass(frozen=True)
class SimOptions:
    drones: int
    waypoints: tuple[Target, ...]
    out: Path
    speedup: float = 10.0
    altitude_m: float = 20.0
    faults: tuple[DroneFault, ...] = ()
    partitions: tuple[PartitionFault, ...] = ()
    timeout_s: float = 600.0
    autopilots: tuple[str, ...] = ()
    agents: AgentSettings = field(default_factory=AgentSettings)
    name: str = "simulated mission"
    coverage: CoverageSpec | None = None
    plan: CoveragePlan | None = None
    """A coverage plan's passes (the mission's) and the plan (its tables, for the cameras)."""
    safety: SafetyVolumes | None = None
    """The plan's geofence and rally points (every drone uploads them before it arms)."""
    sites: tuple[LaunchSite, ...] = ()
    """Where the fleet takes off and lands (a plan's launch sites or home, or `--launch`),
    each drone at one (`survey.launch_sites.assign_drones`, on its pad: `fleetsim.pads`);
    none: one site beside the plant (`launch_point`)."""
    vehicle_params: dict[str, Path] = field(default_factory=dict)
    """Per drone id, the parameter file its stub starts with instead of the recommended
    failsafe set (to see a drone refuse a dangerous one)."""
    telemetry: str | None = None
    """The stub autopilots' stream rates (`FleetOptions.telemetry`)."""


@dataclass
class SimProgress:
    """What the launcher sees while the mission runs (for the progress display)."""

    mission_s: float
    total: int
    done: int
    drones: dict[str, tuple[str, int, int, float]]  # id -> (state, inspected, assigned, batt)
    events: list[FaultEvent]


@dataclass
class SimRun:
    """Everything the report needs, gathered by the launcher."""

    options: SimOptions
    fleet: SimFleet
    spec: MissionSpec
    sites: tuple[LaunchSite, ...]
    """The launch sites with the drones at each."""
    pads: dict[str, tuple[float, float]]
    """Per drone, where it takes off and lands (lat, lon)."""
    started_at: float = 0.0
    ended_at: float = 0.0
    completed: bool = False
    events: list[FaultEvent] = field(default_factory=list)
    planned_routes: dict[str, list[str]] = field(default_factory=dict)
    state: MissionState | None = None
    statuses: dict[str, dict[str, Any]] = field(default_factory=dict)
    partitions_applied: int = 0
    ledgers: list[PartitionLedger] = field(default_factory=list)
    not_applied: list[str] = field(default_factory=list)
    skipped: list[FaultSkipped] = field(default_factory=list)
    stranded: policy.Stranded | None = None
    error: str = ""
    recovery: RecoveryWatch = field(default_factory=lambda: RecoveryWatch(MAX_ATTEMPTS))
    dead: set[str] = field(default_factory=set)  # killed by the fault plan, for good
    link_baseline: list[dict[str, Any]] = field(default_factory=list)
    """Each agent's SwarmLink counters as the mission started (`agent/link_stats.py`)."""
    crews: Crews | None = None  # battery swaps on the ground, when the drones fly sorties
    forecast: Forecast | None = None  # the first whole-fleet auction's sorties and swaps
    predicted_s: float | None = None  # mission time promised then (mission seconds)

    @property
    def launch(self) -> tuple[float, float]:
        """The first site (lat, lon)."""
        return self.sites[0].lat_lon

    def observe_facts(self, msg: FactsUpdate | FactsReply, _sender: str) -> None:
        """Every fact the launcher hears also goes to the open partitions' side replicas."""
        for ledger in self.ledgers:
            ledger.observe(msg.facts)


def launch_point(waypoints: tuple[Target, ...]) -> tuple[float, float]:
    """Where the fleet takes off: south-west of the plant's south-west corner."""
    lat, lon = south_west_corner([(w.lat, w.lon) for w in waypoints])
    frame = LocalFrame(lat, lon)
    point = frame.to_geodetic(np.array([[-LAUNCH_OFFSET_M, -LAUNCH_OFFSET_M, 0.0]]))[0]
    return float(point[0]), float(point[1])


async def run_simulation(
    options: SimOptions, on_progress: Callable[[SimProgress], None] | None = None,
    watch: Callable[[OperatorLink], contextlib.AbstractAsyncContextManager[Any]] | None = None,
) -> SimRun:
    """Fly the mission; `watch(op)`, if given, runs around the operator link's life (the
    live view follows the link inside it)."""
    work = options.out.resolve() / "fleet"
    _clear_previous_run(options.out)
    sites = assign_drones(options.sites or (LaunchSite(DEFAULT_SITE_NAME,
                                                       *launch_point(options.waypoints)),),
                          [str(i + 1) for i in range(options.drones)])
    at = pads(sites)
    fleet = SimFleet(work, FleetOptions(
        drones=options.drones, speedup=options.speedup,
        home=(sites[0].lat, sites[0].lon, HOME_ALT_M), pads=at,
        agents=options.agents, autopilots=options.autopilots,
        gossip=not options.partitions, vehicle_params=options.vehicle_params,
        telemetry=options.telemetry,
    ))
    switch = PartitionSwitch({
        d.drone_id: d.zenoh_port for d in sorted(fleet.drones.values(), key=lambda d: d.instance)
    }) if options.partitions else None
    fleet.write_configs(switch.connect_map() if switch else None)
    if options.plan is not None:
        tables = table_outlines(options.plan)
        for drone in fleet.drones.values():
            write_sim_plant(drone.folder, options.plan.frame.origin, tables)
    spec = MissionSpec.create("sim", options.name, time.time(), options.altitude_m,
                              options.waypoints, coverage=options.coverage,
                              safety=options.safety)
    run = SimRun(options, fleet, spec, sites, at)
    run.state = MissionState()
    run.state.merge(Facts(spec.mission_id, spec=spec))
    operator_toml = work / "operator.toml"
    operator_toml.write_text(
        f'fleet_id = "sim"\nfleet_secret_file = "{fleet.secret_file}"\n\n[swarmlink]\n'
        f"connect = {json.dumps(fleet.endpoints)}\n"
        f'zenoh_config = "{fleet.zenoh_config}"\n'
    )
    operator_cfg = load_operator_config(operator_toml).swarmlink_config()
    async with fleet:
        if switch is not None:
            await switch.start()
        try:
            await fleet.start()
            async with (OperatorLink(operator_cfg, kb_dir=work, serve=False) as op,
                        watch(op) if watch else contextlib.nullcontext()):
                op.client.register(FactsUpdate, run.observe_facts)
                op.client.register(FactsReply, run.observe_facts)
                op.kb.on_change(lambda _new: run.recovery.observe(op.kb.state, run.dead,
                                                                  time.time()))
                try:
                    await wait_for_fleet(op, fleet)
                    run.started_at = time.time()
                    run.link_baseline = [record for drone in fleet.drones.values()
                                         for record in read_link_records(drone.folder)]
                    await op.start_mission(spec)
                    await _fly(run, op, switch, on_progress)
                    await _settle(run, op)
                except Exception as exc:  # the harness failed: still report what happened
                    run.error = f"{type(exc).__name__}: {exc}"
                    log.exception("simulation_failed", error=run.error)
                    run.ended_at = run.ended_at or time.time()
                if op.kb.state.spec is not None:
                    run.state = op.kb.state
                _collect(run, op)
        except Exception as exc:
            run.error = run.error or f"{type(exc).__name__}: {exc}"
            log.exception("simulation_failed", error=run.error)
            run.ended_at = run.ended_at or time.time()
        finally:
            if switch is not None:
                await switch.stop()
    return run


def table_outlines(plan: CoveragePlan) -> list[list[tuple[float, float]]]:
    """Each table's outline (every part of a multi-part target) in the plan's ENU metres."""
    outlines: list[list[tuple[float, float]]] = []
    for target in plan.targets:
        parts = target.enu.geoms if target.enu.geom_type == "MultiPolygon" else [target.enu]
        outlines.extend([(float(x), float(y)) for x, y in part.exterior.coords[:-1]]
                        for part in parts)
    return outlines


def _clear_previous_run(out: Path) -> None:
    """A report folder used before holds that run's fleet (knowledge bases!) and captures:
    start afresh. Only what a simulation writes is removed."""
    for name in ("fleet", "captures"):
        folder = out / name
        if folder.is_dir():
            shutil.rmtree(folder)
    for name in ("summary.json", "map.png"):
        (out / name).unlink(missing_ok=True)


async def _fly(run: SimRun, op: OperatorLink, switch: PartitionSwitch | None,
               on_progress: Callable[[SimProgress], None] | None) -> None:
    schedule = FaultSchedule(run.options.faults)
    injector = FaultInjector(run.fleet, vehicles_die=not run.options.autopilots)
    injector.events = run.events
    partitions = list(run.options.partitions)
    agents = run.options.agents
    if agents.swap_time_s > 0 and not run.options.autopilots:
        run.crews = Crews(run.fleet, agents.crews, agents.swap_time_s,
                          {d: site.name for d, site in site_of(run.sites).items()})
    deadline = time.monotonic() + run.options.timeout_s
    try:
        await _poll(run, op, switch, on_progress, schedule=schedule, injector=injector,
                    partitions=partitions, deadline=deadline)
    finally:
        await injector.cancel_restarts()
        run.ended_at = time.time()
        run.skipped = injector.skipped
        run.not_applied = schedule.never_applied() + [p.describe() for p in partitions]
        for description in run.not_applied:
            log.warning("fault_never_applied", fault=description,
                        why="the drone never reached that share of its work")


def _progress(run: SimRun, op: OperatorLink) -> dict[str, DroneProgress]:
    """Each drone's progress: work items done and left, or captures on a coverage plan."""
    frames = run.options.coverage is not None
    return {
        d: DroneProgress(up=drone.alive and d in op.statuses,
                         on_mission=s is not None and s.mission_id == run.spec.mission_id,
                         inspected=(s.frames_shot if frames else s.inspected) if s else 0,
                         assigned=(s.frames_left if frames else s.assigned) if s else 0)
        for d, drone in run.fleet.drones.items()
        for s in [op.statuses.get(d)]
    }


def whole_fleet_agreed(state: MissionState, alive: Iterable[str]) -> bool:
    """Every waypoint still to do is assigned by an auction every live drone took part in:
    the fleet's first promise. An earlier auction that left drones out (peers not yet
    discovered as the fleet starts) would predict a smaller fleet's mission, and its record
    can arrive before its assignments."""
    fleet = set(alive)
    whole = {r.auction_id for r in state.auctions() if fleet <= set(r.participants)}
    if not whole:
        return False
    assigned = (state.assignment(w) for w in state.remaining(MAX_ATTEMPTS))
    return all(a is not None and a.auction_id in whole for a in assigned)


async def _poll(run: SimRun, op: OperatorLink, switch: PartitionSwitch | None,
                on_progress: Callable[[SimProgress], None] | None, *,
                schedule: FaultSchedule, injector: FaultInjector,
                partitions: list[PartitionFault], deadline: float) -> None:
    """Inject faults and partitions as the mission reaches them, report progress, and
    return once the mission is finished or stranded (or at the deadline)."""
    options, fleet = run.options, run.fleet
    healing: list[tuple[float, PartitionFault]] = []
    total = len(run.spec.waypoints)
    last_resend = time.monotonic()
    while time.monotonic() < deadline:
        await asyncio.sleep(POLL_S)
        injector.reap_restarts()  # an agent that cannot be restarted fails the run
        now = time.time()
        mission_s = (now - run.started_at) * options.speedup
        statuses = {d: s for d, s in op.statuses.items() if fleet.drones[d].alive}
        if time.monotonic() - last_resend > RESEND_MISSION_S and any(
            s.mission_id != run.spec.mission_id for s in statuses.values()
        ):
            op.resend_mission()
            last_resend = time.monotonic()
        if not run.planned_routes and whole_fleet_agreed(
                op.kb.state, (d for d, drone in fleet.drones.items() if drone.alive)):
            run.planned_routes = {
                d: op.kb.state.route_of(d, MAX_ATTEMPTS) for d in fleet.drones
            }
            run.forecast = predict(op.kb.state, run.planned_routes, run.sites, run.pads,
                                   options.agents)
            if run.forecast is not None:
                run.predicted_s = mission_s + run.forecast.mission_time_s
        if run.crews is not None:
            await run.crews.tick(mission_s, statuses)
        for decision in schedule.due(_progress(run, op)):
            if decision.fault.kind == "kill" and not isinstance(decision, Skip):
                run.dead.add(decision.fault.drone_id)
                run.recovery.killed(decision.fault.drone_id, time.time(), op.kb.state)
            await injector.act(decision, mission_s)
        state = op.kb.state
        done = sum(1 for s in state.statuses(MAX_ATTEMPTS)
                   if s.state in (WaypointState.INSPECTED, WaypointState.FAILED))
        for partition in list(partitions):
            if done / max(total, 1) >= partition.fraction and switch is not None:
                partitions.remove(partition)
                for ledger in run.ledgers:
                    ledger.close()
                switch.split(partition.groups)
                run.ledgers.append(PartitionLedger(
                    partition.groups, state.facts(), now, mission_s, done))
                run.partitions_applied += 1
                run.events.append(FaultEvent(partition.describe(), None, now, mission_s))
                if partition.duration_s is not None:
                    healing.append((mission_s + partition.duration_s, partition))
        for heal_at, partition in list(healing):
            if mission_s >= heal_at and switch is not None:
                healing.remove((heal_at, partition))
                _heal(run, switch, partition, now, mission_s)
        _note_merges(run, statuses)
        if on_progress is not None:
            on_progress(SimProgress(mission_s, total, done, {
                d: (s.state_line(), s.inspected, s.assigned, s.battery_pct)
                for d, s in op.statuses.items()
            } | {d: ("killed", 0, 0, 0.0) for d, x in fleet.drones.items() if not x.alive},
                run.events))
        if injector.restarts:
            continue
        if _finished(run, op):
            for _, partition in healing:  # the mission ended before the partition did
                if switch is not None:
                    _heal(run, switch, partition, now, mission_s)
            run.completed = True
            return
        if not healing and _stranded(run, op):
            return


def _heal(run: SimRun, switch: PartitionSwitch, partition: PartitionFault, now: float,
          mission_s: float) -> None:
    switch.heal()
    for ledger in run.ledgers:
        if ledger.healed_at is None:
            ledger.heal(now, mission_s)
    run.events.append(FaultEvent(f"healed {partition.describe()}", None, now, mission_s))


def _note_merges(run: SimRun, statuses: dict[str, DroneStatus]) -> None:
    """A healed partition has merged once every living drone, in a status sent after the
    heal, reports the same knowledge-base digest (statuses come about once a second)."""
    for ledger in run.ledgers:
        if ledger.closed or ledger.healed_at is None:
            continue
        healed_at = ledger.healed_at
        alive = [d for d, drone in run.fleet.drones.items() if drone.alive]
        fresh = [statuses[d] for d in alive if d in statuses and statuses[d].sent_at > healed_at]
        if len(fresh) == len(alive) and len({s.digest for s in fresh}) == 1:
            ledger.close(merged_at=max(s.sent_at for s in fresh))


async def _settle(run: SimRun, op: OperatorLink) -> None:
    """After the mission: give the knowledge bases a moment to agree (with each other and
    with the launcher's replica) so the report reads settled state, not a message in
    flight. A partition still in force cannot agree: then only fresh statuses are awaited."""
    since = time.time()
    divided = any(not ledger.closed and ledger.healed_at is None for ledger in run.ledgers)
    alive = [d for d, drone in run.fleet.drones.items() if drone.alive]

    def settled() -> bool:
        fresh = [op.statuses[d] for d in alive
                 if d in op.statuses and op.statuses[d].sent_at > since]
        if len(fresh) < len(alive):
            return False
        _note_merges(run, op.statuses)
        return divided or {s.digest for s in fresh} == {op.kb.state.digest()}

    await op.wait_until(settled, SETTLE_WAIT_S)
    for ledger in run.ledgers:
        ledger.close()


def _finished(run: SimRun, op: OperatorLink) -> bool:
    """All work done or given up on, and every living drone on the ground."""
    state = op.kb.state
    if state.mission_id != run.spec.mission_id or state.remaining(MAX_ATTEMPTS):
        return False
    for drone_id, drone in run.fleet.drones.items():
        if not drone.alive:
            continue
        status = op.statuses.get(drone_id)
        if (status is None or status.in_air or status.state == "returning"
                or status.mission_id != run.spec.mission_id):
            return False  # "returning" on the ground: landed, not yet reported at rest
    return True


def _stranded(run: SimRun, op: OperatorLink) -> bool:
    """The rest of the work is stranded: every living drone is on the ground, at rest, and
    says its knowledge base's remaining work is stranded (no drone left to take it). The run
    ends then; `run.stranded` says which rows, why, and what would unblock them."""
    state = op.kb.state
    remaining = state.remaining(MAX_ATTEMPTS)
    if state.mission_id != run.spec.mission_id or not remaining:
        return False
    alive = [d for d, drone in run.fleet.drones.items() if drone.alive]
    for drone_id in alive:
        status = op.statuses.get(drone_id)
        if (status is None or status.in_air or status.state.startswith("returning")
                or status.mission_id != run.spec.mission_id
                or status.stranded != len(remaining)):
            return False
    snapshot = policy.FleetSnapshot(None, frozenset(alive) & op.drones,
                                    reported=dict(op.statuses))
    run.stranded = policy.stranded_work(state, snapshot, policy.PolicySettings(
        drone_id=op.client.self_id, max_attempts=MAX_ATTEMPTS, grace_s=0.0))
    return run.stranded is not None


def _collect(run: SimRun, op: OperatorLink) -> None:
    for drone_id, status in op.statuses.items():
        run.statuses[drone_id] = {
            "state": "killed" if not run.fleet.drones[drone_id].alive else status.state,
            "distance_m": status.distance_m, "battery_pct": status.battery_pct,
            "lat": status.lat, "lon": status.lon, "digest": status.digest,
        }
