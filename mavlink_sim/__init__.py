"""A PX4-flavoured stub autopilot speaking MAVLink 2 over UDP, flown by the real MAVSDK.

Layers, inside out:
- sans-IO core (no sockets, no clock of its own): `vehicle` (airframe, `kinematics`,
  `battery`), `tasks` / `navigator` / `mission_runner` (flight modes), `commander`
  (arming, failsafes: `failsafe`, `geofence`), `mission_protocol` (missions, fences, rally
  points), `params`, `bounds` (decoded commands and their parameter bounds), `commands`
  (routing and flight commands), `payload` (camera, `trigger`, `gimbal` commands),
  `camera`, `telemetry`, `streams`, `faults`; `autopilot.Autopilot` ties them into one
  connection object. `wire` packs whatever comes out.
- asyncio edge: `endpoint` (UDP, loopback only), `runner.StubFleet` (N vehicles, one tick
  loop), `control` (JSON-lines control channel on a Unix socket, and its client).

Use from Python::

    from mavlink_sim import StubConfig, StubFleet, control
    async with StubFleet(StubConfig(instance=0, speedup=10, mavlink_port=port, local_port=0,
                                    control_path="/tmp/stub.sock")):
        ...  # MAVSDK: udpin://127.0.0.1:<port>
    control.inject("/tmp/stub.sock", "battery:30")

or from the shell: `pvswarm stub-autopilot --instance 0`.
"""

from mavlink_sim.faults import FaultSpec, parse_fault
from mavlink_sim.runner import DEFAULT_HOME, StubConfig, StubFleet
from mavlink_sim.vehicle import Home

__all__ = ["DEFAULT_HOME", "FaultSpec", "Home", "StubConfig", "StubFleet", "parse_fault"]
