"""A plant of hundreds of passes goes through SwarmLink's default payload bound: the ~50 ha
example plant at 3 cm/px (490 passes) as a MissionStart (the spec is one fact: it cannot be
split), its facts as FactsUpdates (split by `agent.sync`), and its passes as a StartAuction,
each sent between two nodes with the default SwarmLink config. The spec costs about 160 bytes
a pass, so the default (1 MiB) holds the largest auction the fleet accepts too."""

from __future__ import annotations

import msgspec

from agent.kb.facts import AssignmentFact, CoverageFact, Facts, MissionSpec, RejectionFact
from agent.messages import FactsUpdate, MissionStart
from agent.sync import split_facts
from auction.messages import MAX_WAYPOINTS, StartAuction
from auction.model import AuctionId, Participant
from ground.mission_plan import MissionPlan, coverage_work
from survey.camera import PRESETS
from survey.planner import PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.synth import large_plant
from swarmlink import InProcNetwork
from swarmlink.messages import Message

FLEET_DRONES = 20
FACT_ID = "x" * 64  # the longest id a fact may carry


def large_mission() -> tuple[MissionSpec, MissionPlan]:
    plan = plan_coverage(plant_from_geojson(large_plant()), PRESETS["thermal-640"],
                         PlanSettings(gsd_m=0.03))
    work = coverage_work(plan)
    spec = MissionSpec.create("fleet", "large.geojson", 1.0, plan.altitude_m, work.targets,
                              coverage=work.coverage)
    return spec, work


async def test_a_large_plant_goes_through_the_default_payload() -> None:
    spec, work = large_mission()
    ids = [t.id for t in work.targets]
    assert len(ids) >= 400
    network = InProcNetwork()
    sender, receiver = network.node("1"), network.node("2")
    await sender.start()
    await receiver.start()
    got: list[Message] = []
    for kind in (MissionStart, FactsUpdate, StartAuction):
        receiver.client().register(kind, lambda msg, _s: got.append(msg))
    facts = Facts(spec.mission_id, assignments=tuple(
        AssignmentFact(w, "12", FACT_ID, 3, "12", 1, k, 0) for k, w in enumerate(ids)),
        coverage=tuple(CoverageFact(w, "12", FACT_ID, 9, 1.0, cells=((0, 40), (42, 80)),
                                    shots=((0, 80),)) for w in ids),
        rejections=tuple(RejectionFact(w, "12", FACT_ID, 1.0, ("motion blur", "cells 3-7"))
                         for w in ids))
    updates = [FactsUpdate(facts=chunk) for chunk in split_facts(facts)]
    passes = list(work.auction_items(0.0))
    assert all(w.end is not None for w in passes)
    auction = StartAuction(
        auction=AuctionId(3, "12", 1), origin=(37.44, -5.98, 0.0), waypoints=passes,
        participants=[Participant(str(i), 37.44, -5.98, 0.0, 90.0, 2.3, 1200.0, 25.0,
                                  (37.44, -5.98, 0.0)) for i in range(FLEET_DRONES)])
    try:
        client = sender.client()
        client.forward(MissionStart, MissionStart(spec=spec))
        for update in updates:
            client.forward(FactsUpdate, update)
        client.forward(StartAuction, auction)
        await network.settle()
    finally:
        await sender.stop()
        await receiver.stop()
    assert len(got) == 2 + len(updates)
    assert isinstance(got[0], MissionStart) and got[0].spec == spec
    spec_bytes = len(msgspec.msgpack.encode(MissionStart(spec=spec)))
    per_pass = spec_bytes / len(ids)
    assert spec_bytes > 64 * 1024  # more than the old default held
    assert per_pass * MAX_WAYPOINTS < sender.config.max_payload
