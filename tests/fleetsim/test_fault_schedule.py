"""The simulation's fault plan through the launcher's scheduling and injection: random plans
against random progress never raise, inject each fault at most once and never into a dead
drone, and account for every fault (injected, skipped with why, or never reached)."""

from __future__ import annotations

from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsim.faults import DRONE_FAULTS, DroneFault
from fleetsim.fleet import FleetOptions, SimFleet
from fleetsim.inject import FaultInjector
from fleetsim.schedule import DroneProgress, FaultSchedule, Inject, Skip

IDS = ("1", "2", "3", "4")

faults = st.builds(
    DroneFault,
    kind=st.sampled_from(DRONE_FAULTS),
    drone_id=st.sampled_from(IDS),
    fraction=st.floats(0.0, 1.0),
).map(lambda f: DroneFault(f.kind, f.drone_id, f.fraction,
                           26.0 if f.kind == "battery" else None))


@settings(max_examples=200, deadline=None)
@given(plan=st.lists(faults, max_size=8),
       steps=st.lists(st.tuples(st.sampled_from(IDS), st.integers(0, 3), st.booleans()),
                      max_size=30),
       work=st.integers(1, 12))
def test_random_fault_plans_are_each_injected_once_and_never_into_a_dead_drone(
    plan: list[DroneFault], steps: list[tuple[str, int, bool]], work: int,
) -> None:
    schedule = FaultSchedule(plan)
    inspected = dict.fromkeys(IDS, 0)
    dead: set[str] = set()
    restarting: set[str] = set()
    injected: list[DroneFault] = []
    skipped: list[DroneFault] = []
    for drone, progress, comes_back in steps:
        if comes_back:
            restarting.discard(drone)
        inspected[drone] = min(work, inspected[drone] + progress)
        view = {d: DroneProgress(up=d not in dead and d not in restarting, on_mission=True,
                                 inspected=inspected[d], assigned=work - inspected[d])
                for d in IDS}
        for decision in schedule.due(view):
            if isinstance(decision, Skip):
                assert decision.fault.drone_id in dead and "dead" in decision.why
                skipped.append(decision.fault)
                continue
            fault = decision.fault
            assert fault.drone_id not in dead and fault.drone_id not in restarting
            injected.append(fault)
            if fault.kind == "kill":
                dead.add(fault.drone_id)
            elif fault.kind == "restart":
                restarting.add(fault.drone_id)
            if decision.from_shot is not None:
                assert 0 <= decision.from_shot <= work
    assert sorted(map(repr, injected + skipped + schedule.pending)) == sorted(map(repr, plan))
    assert len(schedule.never_applied()) == len(schedule.pending)


def test_a_kill_and_a_battery_drop_due_together_skip_the_drop() -> None:
    schedule = FaultSchedule([DroneFault("kill", "2", 0.18), DroneFault("battery", "2", 0.06,
                                                                        26.0)])
    view = {"2": DroneProgress(up=True, on_mission=True, inspected=2, assigned=8)}
    decisions = schedule.due(view)
    assert [type(d) for d in decisions] == [Inject, Skip]
    assert decisions[1].why == "drone 2 is already dead"  # type: ignore[union-attr]


async def test_a_fault_the_fleet_cannot_carry_out_is_recorded_not_raised(tmp_path: Path) -> None:
    fleet = SimFleet(tmp_path, FleetOptions(drones=2, speedup=10.0, home=(37.44, -5.99, 50.0)))
    injector = FaultInjector(fleet, vehicles_die=True)  # no stub runs: its socket is not there
    await injector.act(Inject(DroneFault("battery", "2", 0.5, 20.0)), mission_s=12.0)
    await injector.act(Skip(DroneFault("glare", "1", 0.5), "drone 1 is already dead"), 12.0)
    assert [s.fault for s in injector.skipped] == ["battery 2@0.5:20", "glare 1@0.5"]
    assert injector.skipped[0].why.startswith("could not be applied:")
    assert injector.events == []
