"""The mission time a plan promises a fleet: the fleet's own auction run offline (in-process
SwarmLink, the participants as the agents state them, each at its launch site:
`survey.launch_sites.assign_drones`) and its routes cut into sorties with each site's crews'
swap queue (`agent.sorties`). What `pvswarm plan --drones N` reports."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from agent import policy
from agent.kb.facts import Facts, MissionSpec
from agent.kb.state import MissionState
from agent.sorties import DroneStart, Forecast, SortieSettings, forecast
from auctionlab.request import RunRequest, fleet_at_sites
from auctionlab.runner import RunResult, run_auction_offline
from ground.mission_plan import MissionPlan
from survey.launch_sites import LaunchSite, assign_drones, site_of


@dataclass(frozen=True)
class FleetForecast:
    """The agreed routes and their forecast, and the sites with the drones at each."""

    routes: dict[str, list[str]]
    forecast: Forecast
    unassigned: tuple[str, ...]
    sites: tuple[LaunchSite, ...]


def mission_state(work: MissionPlan, altitude_m: float) -> MissionState:
    spec = MissionSpec.create("forecast", "forecast", 0.0, work.altitude_m or altitude_m,
                              work.targets, coverage=work.coverage)
    state = MissionState()
    state.merge(Facts(spec.mission_id, spec=spec))
    return state


async def forecast_fleet(work: MissionPlan, drones: int, sites: Sequence[LaunchSite],
                         settings: SortieSettings) -> FleetForecast:
    """`drones` drones (ids 1..N) at their launch sites on full batteries: the auction's
    routes, then sorties. LaunchSiteError for a site that pins a drone not in the fleet."""
    state = mission_state(work, settings.altitude_m)
    policy_settings = policy.PolicySettings(
        drone_id="1", speed_m_s=settings.cruise_m_s, endurance_s=settings.endurance_s,
        reserve_pct=settings.reserve_pct, swap_time_s=settings.swap_time_s)
    terms = policy.participant_terms(state, policy_settings)
    assigned = assign_drones(sites, [str(i + 1) for i in range(drones)])
    at = site_of(assigned)
    fleet = fleet_at_sites(assigned, battery_pct=100.0, speed_m_s=terms.speed_m_s,
                           endurance_s=terms.endurance(settings.endurance_s),
                           reserve_pct=terms.reserve_pct)
    pricing = settings.auction_terms() if settings.swap_time_s > 0 else None
    result: RunResult = await run_auction_offline(RunRequest(work.auction_items(0.0), fleet,
                                                             sorties=pricing))
    if not result.agreed:
        raise RuntimeError(f"the auction did not agree: {result.detail}")
    starts = [DroneStart(d.id, at[d.id].lat_lon, at[d.id].lat_lon, crews_at=at[d.id].name)
              for d in fleet]
    got = forecast(state, result.routes, starts, settings)
    return FleetForecast(result.routes, got, tuple(result.unassigned), assigned)
