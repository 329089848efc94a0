"""`pvswarm mission start|status|watch|abort`: the operator's commands, from a laptop on the
fleet's network. Starting a mission needs no ground station afterwards: the command may exit."""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

PEER_SETTLE_S = 1.0
EX_CONFIG = 78  # a config that cannot be used, as the agent's own exit status
CONFIG_SEARCH = (Path("~/.config/pvswarm/operator.toml"), Path("/etc/pvswarm/operator.toml"),
                 Path("/etc/pvswarm/agent.toml"))


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser("mission", help="start, follow or abort a fleet mission")
    sub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--config", type=Path, default=None,
                       help="operator (or agent) TOML with fleet_id, fleet_secret_file and "
                            "[swarmlink]; default: " + ", ".join(str(c) for c in CONFIG_SEARCH))
        q.add_argument("--fleet", default=None, help="fleet id (overrides the config's)")
        q.add_argument("--wait", type=float, default=10.0,
                       help="seconds to wait for drones to answer (default 10)")

    start = sub.add_parser("start", help="hand a plan to every reachable drone")
    start.add_argument("plan", type=Path,
                       help="a coverage plan (pvswarm plan), GeoJSON (points or panel-row "
                            "lines), QGroundControl .plan, or CSV id,lat,lon[,alt_m]")
    start.add_argument("--altitude", type=float, default=20.0,
                       help="inspection altitude above home for waypoints without one, m "
                            "(a coverage plan flies its own)")
    start.add_argument("--name", default=None, help="mission name (default: the file name)")
    start.add_argument("--skip-refused", action="store_true",
                       help="send the plan without the items it says cannot be flown")
    start.add_argument("--irradiance", type=float, default=None, metavar="W/M2",
                       help="irradiance in the module plane measured on site (IEC TS 62446-3 "
                            "wants >= 600 for thermal results)")
    start.add_argument("--ambient-temp", type=float, default=None, metavar="C",
                       help="ambient temperature measured on site, °C")
    start.add_argument("--wind", type=float, default=None, metavar="M/S",
                       help="wind speed measured on site, m/s")
    start.add_argument("--no-ask", action="store_true",
                       help="do not ask for the site conditions not given (asked on a terminal)")
    common(start)
    start.set_defaults(handler=run_start)

    status = sub.add_parser("status", help="live view of every drone (Ctrl-C to leave)")
    status.add_argument("--once", action="store_true", help="print one snapshot and exit")
    status.add_argument("--json", action="store_true", help="one JSON object (implies --once)")
    common(status)
    status.set_defaults(handler=run_status)

    watch = sub.add_parser("watch", help="a live map of the fleet in the browser (read-only)")
    watch.add_argument("--http", default="127.0.0.1:8470", metavar="HOST:PORT",
                       help="where to serve the page (default 127.0.0.1:8470); any address but "
                            "loopback needs the access token printed at start")
    watch.add_argument("--tiles", default=None, metavar="URL",
                       help="a map tile URL template ({z}/{x}/{y}) where a network has one")
    watch.add_argument("--require-token", action="store_true",
                       help="ask for the access token on loopback too")
    watch.add_argument("--plan", type=Path, default=None, metavar="PLAN",
                       help="a coverage plan file (pvswarm plan): draw its tables and passes")
    common(watch)
    watch.set_defaults(handler=run_watch)

    swapped = sub.add_parser("swapped", help="the crew put a fresh battery in DRONE: it "
                                             "flies its next sortie")
    swapped.add_argument("drone", metavar="DRONE", help="the drone's id")
    common(swapped)
    swapped.set_defaults(handler=run_swapped)

    abort = sub.add_parser("abort", help="every drone returns and lands")
    abort.add_argument("--mission", default=None, help="mission id (default: the current one)")
    common(abort)
    abort.set_defaults(handler=run_abort)


def _operator(args: argparse.Namespace) -> Any:
    """The operator link's SwarmLink config, or SystemExit(2) with the reason."""
    from agent.config import ConfigError, load_operator_config

    path = args.config
    if path is None:
        path = next((c.expanduser() for c in CONFIG_SEARCH if c.expanduser().exists()), None)
        if path is None:
            _fail("no operator config found; pass --config FILE")
    try:
        return load_operator_config(path, args.fleet).swarmlink_config()
    except (ConfigError, ValueError) as exc:
        _fail(str(exc), EX_CONFIG)


def _fail(message: str, code: int = 2) -> NoReturn:
    print(f"pvswarm mission: {message}", file=sys.stderr)
    raise SystemExit(code)


def run_start(args: argparse.Namespace) -> int:
    from agent.kb.facts import MissionSpec
    from ground.plan_file import PlanError, check_sendable
    from pvswarm.plan_input import reviewed_plan

    try:
        work = reviewed_plan(args.plan, skip_refused=args.skip_refused)
    except PlanError as exc:
        _fail(f"{exc}; nothing was sent")
    if not 0 < args.altitude <= 120:
        _fail("--altitude must be within (0, 120] m")
    ask = None if args.no_ask or not sys.stdin.isatty() else input
    try:
        conditions = site_conditions(args.irradiance, args.ambient_temp, args.wind, ask)
    except ValueError as exc:
        _fail(f"{exc}; nothing was sent")
    for warning in condition_warnings(conditions):
        print(f"warning: {warning}", file=sys.stderr)
    link = _operator(args)
    spec = MissionSpec.create(link.fleet_id, args.name or args.plan.name, time.time(),
                              work.altitude_m or args.altitude, work.targets,
                              coverage=work.coverage, safety=work.safety,
                              conditions=conditions)
    try:
        check_sendable(spec, link.max_payload)
    except PlanError as exc:
        _fail(f"{args.plan}: {exc}; nothing was sent")
    return asyncio.run(_start(link, spec, args.wait, work.launch_sites))


CONDITION_PROMPTS = {"irradiance_w_m2": "irradiance in the module plane, W/m²",
                     "ambient_temp_c": "ambient temperature, °C", "wind_m_s": "wind speed, m/s"}


def site_conditions(irradiance: float | None, ambient_temp: float | None, wind: float | None,
                    ask: Callable[[str], str] | None = None) -> Any:
    """The site conditions given (and, with `ask`, those not given asked for; an empty
    answer is not measured); ValueError names the one out of its range."""
    import msgspec

    from agent.kb.conditions import SiteConditions

    values: dict[str, float | None] = {"irradiance_w_m2": irradiance,
                                       "ambient_temp_c": ambient_temp, "wind_m_s": wind}
    for key, prompt in CONDITION_PROMPTS.items():
        if values[key] is None and ask is not None:
            answer = ask(f"{prompt} (empty: not measured): ").strip()
            try:
                values[key] = float(answer) if answer else None
            except ValueError:
                raise ValueError(f"{prompt}: {answer!r} is not a number") from None
    try:
        return msgspec.convert(values, SiteConditions)
    except msgspec.ValidationError as exc:
        raise ValueError(f"site conditions: {exc}") from None


def condition_warnings(conditions: Any) -> list[str]:
    """What the operator is told before the mission goes out (IEC TS 62446-3)."""
    from agent.kb.conditions import MIN_IRRADIANCE_W_M2

    if conditions.too_dark_for_thermal:
        return [f"irradiance {conditions.irradiance_w_m2:g} W/m² is below "
                f"{MIN_IRRADIANCE_W_M2:g} W/m²: thermal results will not meet IEC TS 62446-3"]
    return []


async def _start(link: Any, spec: Any, wait_s: float, sites: tuple[Any, ...] = ()) -> int:
    from ground.operator_link import OperatorLink

    async with OperatorLink(link) as op:
        if not await op.wait_until(lambda: bool(op.drones), wait_s):
            _fail(f"no drone of fleet {link.fleet_id!r} answered within {wait_s:g} s", 1)
        await asyncio.sleep(PEER_SETTLE_S)  # the other drones' liveliness arrives right after
        await op.start_mission(spec)

        def accepted() -> set[str]:
            return {d for d, s in op.statuses.items() if s.mission_id == spec.mission_id}

        deadline = time.monotonic() + wait_s
        while accepted() < set(op.drones) and time.monotonic() < deadline:
            await op.wait_until(lambda: accepted() >= set(op.drones), 2.0)
            op.resend_mission()
        got = sorted(accepted())
        items = f"{len(spec.passes)} passes" if spec.passes else f"{len(spec.waypoints)} waypoints"
        print(f"mission {spec.mission_id} ({items}) sent to fleet "
              f"{link.fleet_id}: accepted by {len(got)} drone(s): {', '.join(got) or 'none'}")
        missing = sorted(set(op.drones) - set(got))
        if missing:
            print(f"not confirmed yet: {', '.join(missing)} (they will get it from their peers)")
        for line in site_lines(sites, {d: (s.lat, s.lon) for d, s in op.statuses.items()}):
            print(line)
        return 0 if got else 1


def site_lines(sites: tuple[Any, ...], positions: dict[str, tuple[float, float]]) -> list[str]:
    """The plan's launch sites with the drones the rule puts at each (the drones that
    answered, in id order), and a warning for each drone standing away from its own: the
    crew swaps its batteries at its site."""
    from auction.model import sort_drones
    from survey.launch_sites import LaunchSiteError, assign_drones, misplaced

    if not sites or not positions:
        return []
    try:
        assigned = assign_drones(sites, sort_drones(positions))
    except LaunchSiteError as exc:
        return [f"warning: {exc}"]
    lines = [f"launch site {s.describe()}: drones {', '.join(s.drones) or 'none'}"
             for s in assigned]
    lines += [f"warning: drone {d} stands {metres:.0f} m from its launch site {site.name}"
              for d, site, metres in misplaced(assigned, positions)]
    return lines


def run_status(args: argparse.Namespace) -> int:
    return asyncio.run(_status(_operator(args), args.wait, args.once or args.json, args.json))


async def _status(link: Any, wait_s: float, once: bool, as_json: bool) -> int:
    from rich.console import Console
    from rich.live import Live

    from agent.config import MissionSettings
    from agent.kb.state import WaypointState
    from ground.operator_link import OperatorLink
    from pvswarm.sim_view import drone_table

    async with OperatorLink(link, serve=False) as op:
        await op.wait_until(lambda: bool(op.drones) and set(op.drones) <= set(op.statuses),
                            wait_s)
        await asyncio.sleep(min(2.5, wait_s))  # one digest round brings the mission state

        def snapshot() -> dict[str, Any]:
            state = op.kb.state
            counts = {s.value: 0 for s in WaypointState}
            for status in state.statuses(MissionSettings().max_attempts):
                counts[status.state.value] += 1
            stranded = max((s.stranded for s in op.statuses.values()), default=0)
            return {
                "mission_id": op.current_mission_id(), "waypoints": counts,
                "stranded": stranded,
                "drones": {d: {"state": s.state, "battery_pct": round(s.battery_pct, 1),
                               "sortie": s.sortie, "sorties": s.sorties,
                               "next_swap_s": s.next_swap_s,
                               "inspected": s.inspected, "assigned": s.assigned,
                               "in_air": s.in_air, "lat": s.lat, "lon": s.lon,
                               "reachable": d in op.drones}
                           for d, s in sorted(op.statuses.items())},
            }

        def table() -> Any:
            snap = snapshot()
            line = {d: s.state_line() for d, s in op.statuses.items()}
            rows = {d: (line[d] if v["reachable"] else f"unreachable ({v['state']})",
                        v["inspected"], v["assigned"], v["battery_pct"])
                    for d, v in snap["drones"].items()}
            counts = snap["waypoints"]
            stuck = (f" ({snap['stranded']} stranded: no live drone can take them; a drone "
                     f"joining would)" if snap["stranded"] else "")
            return drone_table(rows, f"mission {snap['mission_id'] or '-'}: "
                                     f"{counts['inspected']} inspected, {counts['failed']} failed,"
                                     f" {counts['assigned'] + counts['unassigned']} to do{stuck}")

        if as_json:
            print(json.dumps(snapshot(), sort_keys=True))
            return 0 if op.statuses else 1
        console = Console()
        if once:
            console.print(table())
            return 0 if op.statuses else 1
        with Live(table(), console=console, refresh_per_second=2) as live:
            try:
                while True:
                    await asyncio.sleep(0.5)
                    live.update(table())
            except asyncio.CancelledError:
                pass
        return 0


def run_watch(args: argparse.Namespace) -> int:
    from agent.config import MissionSettings
    from ground.web import LiveView, parse_bind
    from ground.web.plant import PlantSource, plan_layers, points_only

    try:
        bind = parse_bind(args.http)
    except ValueError as exc:
        _fail(f"--http {exc}")
    plant: PlantSource = points_only
    if args.plan is not None:
        from survey.files import FileProblem, read_plan

        try:
            plant = plan_layers(read_plan(args.plan))
        except FileProblem as exc:
            _fail(str(exc))
    link = _operator(args)
    view = LiveView(bind, fleet_id=link.fleet_id, max_attempts=MissionSettings().max_attempts,
                    tiles=args.tiles, require_token=args.require_token, plant=plant)
    return asyncio.run(_watch(link, view))


async def _watch(link: Any, view: Any) -> int:
    """Join as a listening operator (it sends no mission command) and serve the page until
    interrupted."""
    from ground.operator_link import OperatorLink

    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    bind = view.bind
    async with OperatorLink(link, serve=False) as op:
        try:
            url = await view.start()
        except OSError as exc:
            _fail(f"cannot serve on {bind.host}:{bind.port}: {exc.strerror or exc}")
        try:
            async with view.watching(op):
                print(f"live view of fleet {link.fleet_id}: {url}", flush=True)
                if view.guard.token is not None:
                    print("the page needs the token in this URL; it is printed only here",
                          flush=True)
                await stop.wait()
        finally:
            await view.stop()
    return 0


def run_swapped(args: argparse.Namespace) -> int:
    return asyncio.run(_swapped(_operator(args), args.drone, args.wait))


async def _swapped(link: Any, drone: str, wait_s: float) -> int:
    from agent.sorties import AWAITING_SWAP
    from ground.operator_link import OperatorLink

    async with OperatorLink(link, serve=False) as op:
        await op.wait_until(lambda: drone in op.statuses, wait_s)
        if drone not in op.statuses:
            _fail(f"drone {drone} did not answer within {wait_s:g} s", 1)
        if not op.statuses[drone].state.startswith(AWAITING_SWAP):
            _fail(f"drone {drone} is not waiting for a battery swap "
                  f"({op.statuses[drone].state})", 1)
        op.battery_swapped(drone)
        await op.wait_until(
            lambda: not op.statuses[drone].state.startswith(AWAITING_SWAP), wait_s)
        state = op.statuses[drone].state
        print(f"drone {drone}: {state}")
        return 1 if state.startswith(AWAITING_SWAP) else 0


def run_abort(args: argparse.Namespace) -> int:
    return asyncio.run(_abort(_operator(args), args.mission, args.wait))


async def _abort(link: Any, mission_id: str | None, wait_s: float) -> int:
    from ground.operator_link import OperatorLink

    async with OperatorLink(link, serve=False) as op:
        await op.wait_until(lambda: bool(op.drones) and set(op.drones) <= set(op.statuses),
                            wait_s)
        target = mission_id or op.current_mission_id()
        if not target:
            _fail("no mission is running (no drone reports one); pass --mission ID", 1)
        op.abort(target)

        def leaving() -> set[str]:
            return {d for d, s in op.statuses.items() if s.mission_id == target and (
                s.state in ("returning", "aborted") or not s.in_air)}

        await op.wait_until(lambda: leaving() >= set(op.drones), wait_s)
        got = sorted(leaving())
        print(f"abort of mission {target} sent; returning or landed: {', '.join(got) or 'none'}")
        return 0 if got else 1

