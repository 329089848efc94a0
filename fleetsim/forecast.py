"""The mission time the fleet can promise at its first whole-fleet auction: every drone's route cut
into sorties and the crews' swap queue (`agent.sorties`), each drone from its pad at its launch
site (the site's crews swap its batteries), full batteries, the simulated drones' settings."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from agent.config import FlightConfig
from agent.kb.state import MissionState
from agent.sorties import DroneStart, Forecast, SortieSettings, forecast
from fleetsim.fleet import AgentSettings
from survey.launch_sites import LaunchSite, site_of


def sortie_settings(agents: AgentSettings, altitude_m: float) -> SortieSettings:
    """The sortie model of a simulated drone (its config: the sim's settings over the
    agent's defaults)."""
    flight = FlightConfig()
    return SortieSettings(
        endurance_s=agents.endurance_s or flight.endurance_s,
        reserve_pct=flight.battery_reserve_pct, cruise_m_s=flight.cruise_speed_m_s,
        hover_s=flight.capture_hover_s, altitude_m=altitude_m,
        swap_time_s=agents.swap_time_s, crews=agents.crews)


def predict(state: MissionState, routes: Mapping[str, Sequence[str]],
            sites: Sequence[LaunchSite], pads: Mapping[str, tuple[float, float]],
            agents: AgentSettings) -> Forecast | None:
    """The forecast of the agreed `routes` (None for a mission without a spec)."""
    if state.spec is None:
        return None
    at = site_of(sites)
    starts = [DroneStart(d, pads[d], pads[d], crews_at=at[d].name) for d in routes]
    return forecast(state, routes, starts, sortie_settings(agents, state.spec.altitude_m))
