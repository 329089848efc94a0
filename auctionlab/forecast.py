"""The mission time a plan promises a fleet: the fleet's own auction run offline (in-process
SwarmLink, the participants as the agents state them) and its routes cut into sorties with
the crews' swap queue (`agent.sorties`). What `pvswarm plan --drones N` reports."""

from __future__ import annotations

from dataclasses import dataclass

from agent import policy
from agent.kb.facts import Facts, MissionSpec
from agent.kb.state import MissionState
from agent.sorties import DroneStart, Forecast, SortieSettings, forecast
from auction.model import Participant
from auctionlab.request import RunRequest
from auctionlab.runner import RunResult, run_auction_offline
from ground.mission_plan import MissionPlan


@dataclass(frozen=True)
class FleetForecast:
    """The agreed routes and their forecast."""

    routes: dict[str, list[str]]
    forecast: Forecast
    unassigned: tuple[str, ...]


def mission_state(work: MissionPlan, altitude_m: float) -> MissionState:
    spec = MissionSpec.create("forecast", "forecast", 0.0, work.altitude_m or altitude_m,
                              work.targets, coverage=work.coverage)
    state = MissionState()
    state.merge(Facts(spec.mission_id, spec=spec))
    return state


async def forecast_fleet(work: MissionPlan, drones: int, launch: tuple[float, float],
                         settings: SortieSettings) -> FleetForecast:
    """`drones` drones at `launch` on full batteries: the auction's routes, then sorties."""
    state = mission_state(work, settings.altitude_m)
    policy_settings = policy.PolicySettings(
        drone_id="1", speed_m_s=settings.cruise_m_s, endurance_s=settings.endurance_s,
        reserve_pct=settings.reserve_pct, swap_time_s=settings.swap_time_s)
    terms = policy.participant_terms(state, policy_settings)
    fleet = tuple(Participant(str(i + 1), launch[0], launch[1], 0.0, 100.0, terms.speed_m_s,
                              terms.endurance(settings.endurance_s), terms.reserve_pct)
                  for i in range(drones))
    result: RunResult = await run_auction_offline(RunRequest(work.auction_items(0.0), fleet))
    if not result.agreed:
        raise RuntimeError(f"the auction did not agree: {result.detail}")
    starts = [DroneStart(d.id, launch, launch) for d in fleet]
    got = forecast(state, result.routes, starts, settings)
    return FleetForecast(result.routes, got, tuple(result.unassigned))
