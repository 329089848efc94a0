"""The simulation's report: a JSON summary, the captures, and the map of planned and flown routes.

Detection comes from the agents' own structured logs: a kill until a survivor logs the peer
lost. Recovery is a kill until every row the dead drone still had is done or assigned to a
living drone (`fleetsim/recovery.py`, from the launcher's replica); `recovery_grace_s` is
the part of it the conservative partition policy held the rows on purpose.

`outcome` says how the run ended: `complete` (every row inspected or failed), `stranded`
(the rest is listed in `stranded`, with why and what would unblock it), `timed out`, or
`error: ...` (the harness itself failed; the rest of the summary is what it saw until then).

A coverage plan's run counts passes where a point plan counts waypoints (`waypoints_*`;
`passes_total` is the plan's number of passes) and adds the report's coverage keys,
recomputed from the captures' sidecars (`coverage_fraction`, `uncovered_m2`, `gsd_cm_max`,
`refly_segments`: stretches still to re-fly at the end, ...), `captures_accepted` and
`captures_rejected` (frames), `pass_attempts_failed` (flights of a pass that ended with
cells uncovered) and `refly_flown` (flights of a pass after its first: a gap re-flown, a
lost or handed-off drone's stretch taken over). A pass is duplicated when two flights shot
an accepted frame at the same planned capture. `pass_heading_error_deg` (worst per pass),
`pass_heading_error_deg_max` and `pass_heading_samples` measure the heading each pass was
flown at in the drones' tracks (`fleetsim/heading.py`).

Launch sites: `launch_sites` lists each site with its drones; per drone, `site`, `landings`,
and from its flown track the worst `takeoff_offset_m_max` and `landing_offset_m_max` from
its pad at its site (`fleetsim/pads.py`; with `--autopilot`, from its first take-off).

Partitions: `waypoints_duplicated` counts waypoints with more than one accepted capture in
the merged knowledge, whatever caused them; `merge_conflicts` counts waypoints that two
sides of a partition each held for one of their own drones at once (fleetsim/sides.py
rebuilds what each side believed), so in a partition duplicates <= conflicts.
`partition_merges` details each partition, with `merged_after_s`: heal until every
living drone reported one digest (statuses come once a second, so about ±1 s).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import msgspec

from agent.coverage import from_ranges
from agent.kb.facts import FACT_KINDS
from agent.kb.state import MissionState, WaypointState
from agent.link_stats import read_link_records
from agent.track import read_flights, read_track
from fleetsim.heading import heading_keys
from fleetsim.link_load import link_load
from fleetsim.runner import MAX_ATTEMPTS, SimRun
from ground.report import Conditions
from ground.report import write_report as write_mission_report
from ground.report_map import CoverageLayer, draw_routes
from survey.launch_sites import metres_between, site_of
from survey.planner import CoveragePlan


def _log_events(path: Path) -> Iterator[dict[str, Any]]:
    if not path.exists():
        return
    with path.open(encoding="utf-8", errors="replace") as handle:
        for line in handle:
            if not line.startswith("{"):
                continue
            try:
                event = json.loads(line)
                event["_t"] = datetime.fromisoformat(event["timestamp"]).timestamp()
            except (ValueError, KeyError, TypeError):
                continue
            yield event


def detection_latencies(run: SimRun) -> dict[str, float]:
    """Seconds per killed drone until a survivor logged it lost."""
    detection: dict[str, float] = {}
    kills = {e.drone_id: e.at for e in run.events
             if e.drone_id is not None and e.description.startswith("kill")}
    survivors = [d for d in run.fleet.drones.values() if d.alive]
    for dead, killed_at in kills.items():
        seen: list[float] = []
        for drone in survivors:
            lost = [e["_t"] for e in _log_events(drone.agent_log) if e["_t"] >= killed_at
                    and e.get("event") == "peer_lost" and e.get("peer") == dead]
            if lost:
                seen.append(min(lost))
        if seen:
            detection[dead] = round(min(seen) - killed_at, 3)
    return detection


def outcome(run: SimRun) -> str:
    if run.error:
        return f"error: {run.error}"
    if run.completed:
        return "complete"
    if run.stranded is not None:
        return "stranded"
    return "timed out"


def shot_twice(state: MissionState, pass_id: str) -> bool:
    """Did two flights of the pass shoot an accepted frame at the same planned capture?"""
    seen: set[int] = set()
    for fact in state.coverage(pass_id):
        shots = from_ranges(fact.shots)
        if shots & seen:
            return True
        seen |= shots
    return False


def pass_keys(state: MissionState) -> dict[str, Any]:
    """What a coverage plan's run adds from the merged knowledge (see the module docstring)."""
    flights = {w: len(state.coverage(w)) for w in state.passes}
    return {
        "passes_total": len(state.passes),
        "pass_attempts_failed": sum(len(state.rejections(w)) for w in state.passes),
        "refly_flown": sum(max(0, n - 1) for n in flights.values()),
        "pass_flights": sum(flights.values()),
    }


def summarise(run: SimRun) -> dict[str, Any]:
    state = run.state
    assert state is not None
    statuses = state.statuses(MAX_ATTEMPTS)
    inspected = [s for s in statuses if s.state is WaypointState.INSPECTED]
    duplicated = [s for s in inspected if len(state.inspections(s.waypoint_id)) > 1
                  or (s.waypoint_id in state.passes and shot_twice(state, s.waypoint_id))]
    failed = [s for s in statuses if s.state is WaypointState.FAILED]
    stranded = run.stranded
    agents = run.options.agents
    grace_wall = (agents.partition_grace_s / run.options.speedup
                  if agents.partition_policy == "conservative" else 0.0)
    recovery = run.recovery.latencies()
    per_drone: dict[str, dict[str, Any]] = {}
    for drone_id in run.fleet.drones:
        status = run.statuses.get(drone_id, {})
        per_drone[drone_id] = {
            "state": status.get("state", "never seen"),
            "assigned": sum(1 for s in statuses if s.drone_id == drone_id),
            "inspected": sum(1 for s in statuses if drone_id in s.inspected_by),
            "distance_m": round(float(status.get("distance_m", 0.0)), 1),
            "digest": status.get("digest", ""),
            **site_keys(run, drone_id),
        }
    distances = [p["distance_m"] for p in per_drone.values()]
    digests = {s.get("digest") for d, s in run.statuses.items() if run.fleet.drones[d].alive}
    merges = [ledger.summary() for ledger in run.ledgers]
    return {
        "completed": run.completed,
        "outcome": outcome(run),
        "waypoints_total": len(statuses),
        "waypoints_inspected": len(inspected),
        "waypoints_duplicated": len(duplicated),
        "waypoints_failed": len(failed),
        "waypoints_stranded": len(stranded.work) if stranded else 0,
        "captures_rejected": sum(s.rejections for s in statuses),
        "failed": {s.waypoint_id: list(s.reasons) for s in failed},
        "stranded": {w: stranded.reason for w in stranded.work} if stranded else {},
        "unblock": stranded.unblock if stranded else "",
        "auctions": len({a.auction_id for a in state.auctions()}),
        "detection_latency_s": detection_latencies(run),
        "recovery_latency_s": recovery,
        "recovery_grace_s": {d: round(grace_wall, 3) for d in recovery},
        "mission_time_s": round((run.ended_at - run.started_at) * run.options.speedup, 1),
        "wall_time_s": round(run.ended_at - run.started_at, 1),
        "speedup": run.options.speedup,
        "partition_policy": run.options.agents.partition_policy,
        "partition_grace_s": run.options.agents.partition_grace_s,
        "total_distance_m": round(sum(distances), 1),
        "makespan_m": round(max(distances, default=0.0), 1),
        "per_drone": per_drone,
        "launch_sites": [site.to_json() for site in run.sites],
        "faults": [{"fault": e.description, "mission_s": round(e.mission_s, 1)}
                   for e in run.events],
        "faults_not_applied": run.not_applied,
        "faults_skipped": [{"fault": f.fault, "why": f.why} for f in run.skipped],
        "partitions": run.partitions_applied,
        "partition_merges": merges,
        "merge_conflicts": sum(m["merge_conflicts"] for m in merges),
        "knowledge_bases_equal": len(digests) == 1,
        "kb_digest": next(iter(digests)) if len(digests) == 1 else None,
        **(pass_keys(state) if state.passes else {}),
        **(heading_keys((d.folder / "track.csv" for d in run.fleet.drones.values()), state)
           if state.passes else {}),
        **kb_size(state),
        **link_load(run.link_baseline, [record for drone in run.fleet.drones.values()
                                        for record in read_link_records(drone.folder)]),
        **sortie_keys(run),
    }


def site_keys(run: SimRun, drone_id: str) -> dict[str, Any]:
    """A drone's launch site, and from its flown track how far each take-off and landing was
    from its pad there (the worst of each, metres; null before any) and how many landings.
    Vehicles the sim did not start (`--autopilot`) stand where they are: their first take-off
    is the pad."""
    flights = read_flights(run.fleet.drones[drone_id].folder / "track.csv")
    pad = (flights[0][0] if run.options.autopilots and flights else run.pads[drone_id])
    takeoffs = [metres_between(pad, up) for up, _ in flights]
    landings = [metres_between(pad, down) for _, down in flights if down is not None]
    return {
        "site": site_of(run.sites)[drone_id].name,
        "landings": len(landings),
        "takeoff_offset_m_max": round(max(takeoffs), 1) if takeoffs else None,
        "landing_offset_m_max": round(max(landings), 1) if landings else None,
    }


def kb_size(state: MissionState) -> dict[str, int]:
    """The merged knowledge beyond the spec: facts, and their bytes as stored and sent."""
    facts = msgspec.structs.replace(state.facts(), spec=None)
    return {"kb_facts": sum(len(facts.of_kind(kind)) for kind in FACT_KINDS),
            "kb_bytes": len(msgspec.msgpack.encode(facts))}


def sortie_keys(run: SimRun) -> dict[str, Any]:
    """Sorties flown, swaps, time on the ground, and the mission time promised at the first
    auction (`fleetsim.forecast`) against the one achieved."""
    agents = run.options.agents
    keys: dict[str, Any] = {
        "endurance_s": agents.endurance_s, "swap_time_s": agents.swap_time_s,
        "crews": agents.crews,
        "mission_time_predicted_s": (round(run.predicted_s, 1) if run.predicted_s is not None
                                     else None),
    }
    if run.forecast is not None:
        keys["sorties_predicted"] = {d: len(s) for d, s in run.forecast.sorties.items()}
    if run.crews is not None:
        keys.update(run.crews.summary())
    return keys


def write_report(run: SimRun, plan: CoveragePlan | None = None,
                 conditions: Conditions | None = None) -> dict[str, Any]:
    """Write summary.json, map.png, captures/ and the mission report built from the
    captures' sidecars (`ground.report`: footprints, routes, geo.txt, PV-Hawk layout) under
    the run's output folder. With the coverage `plan` flown, the summary's coverage keys are
    the report's, recomputed from the sidecars' footprints."""
    out = run.options.out
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(run)
    state = run.state
    assert state is not None
    captures = out / "captures"
    for drone_id, drone in run.fleet.drones.items():
        source = drone.folder / "captures" / state.mission_id
        if source.is_dir():
            shutil.copytree(source, captures / drone_id, dirs_exist_ok=True)
    report = write_mission_report(captures, out, plan=plan, conditions=conditions,
                                  draw_map=False)
    if report.coverage is not None:
        summary.update(report.coverage.summary())
        summary["captures_accepted"] = report.summary["captures_accepted"]
        summary["captures_rejected"] = report.summary["captures_rejected"]
    summary["warnings"] = report.summary["warnings"]
    summary["report"] = str(out / "report.json")
    summary["map"] = str(draw_map(run, state, out / "map.png", report.coverage_layer()))
    summary["captures"] = str(captures)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    summary["summary"] = str(out / "summary.json")
    return summary


def draw_map(run: SimRun, state: MissionState, path: Path,
             coverage: CoverageLayer | None = None) -> Path:
    waypoints = {w.id: (w.lat, w.lon) for w in run.spec.waypoints}
    flown = {d: read_track(drone.folder / "track.csv") for d, drone in run.fleet.drones.items()}
    failed = {d: track[-1] for d, track in flown.items()
              if not run.fleet.drones[d].alive and track}
    starts = {d: track[0] if track else run.pads[d] for d, track in flown.items()}
    unassigned = [s.waypoint_id for s in state.statuses(MAX_ATTEMPTS)
                  if s.state is WaypointState.FAILED]
    return draw_routes(
        path, waypoints, run.planned_routes or {}, starts=starts, flown=flown, failed=failed,
        unassigned=unassigned, coverage=coverage,
        title=f"{len(run.fleet.drones)} drones, {len(waypoints)} "
              f"{'passes' if state.passes else 'waypoints'}"
              + (f" — {', '.join(e.description for e in run.events)}" if run.events else ""),
    )
